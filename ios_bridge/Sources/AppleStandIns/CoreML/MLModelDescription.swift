// Linux stand-in for the part of Core ML that CoreMLPoseModel and CompiledModelCache use. Compiled only
// where `import CoreML` is impossible, so an app on an Apple platform never sees it: there these names are
// Apple's. Signatures transcribed from developer.apple.com/documentation/coreml (each declaration quotes the
// signature it stands in for); behaviour is supplied by tests (`MLModel.standInLoader`,
// `MLModel(standIn:configuration:)`), never by real inference.
#if !canImport(CoreML)
import Foundation

/// Stand-in of `MLModelDescription`: `metadata`, `inputDescriptionsByName`, `outputDescriptionsByName`,
/// `stateDescriptionsByName`.
public final class MLModelDescription {
    /// `var metadata: [MLModelMetadataKey : Any] { get }`
    public let metadata: [MLModelMetadataKey: Any]
    public let inputDescriptionsByName: [String: MLFeatureDescription]
    public let outputDescriptionsByName: [String: MLFeatureDescription]
    /// `var stateDescriptionsByName: [String : MLFeatureDescription] { get }` (iOS 18+ in Core ML).
    public let stateDescriptionsByName: [String: MLFeatureDescription]

    init(creatorDefined: [String: String], inputs: [String: [Int]], outputs: [String: [Int]], states: [String: [Int]] = [:]) {
        metadata = [.creatorDefinedKey: creatorDefined]
        func describe(_ d: [String: [Int]], _ t: MLMultiArrayDataType) -> [String: MLFeatureDescription] {
            Dictionary(uniqueKeysWithValues: d.map { ($0.key, MLFeatureDescription(name: $0.key, shape: $0.value, dataType: t)) })
        }
        inputDescriptionsByName = describe(inputs, .float32)
        outputDescriptionsByName = describe(outputs, .float32)
        stateDescriptionsByName = describe(states, .float16)
    }
}
#endif
