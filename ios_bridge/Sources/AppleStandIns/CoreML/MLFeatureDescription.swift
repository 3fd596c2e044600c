// Linux stand-in for the part of Core ML that CoreMLPoseModel and CompiledModelCache use. Compiled only
// where `import CoreML` is impossible, so an app on an Apple platform never sees it: there these names are
// Apple's. Signatures transcribed from developer.apple.com/documentation/coreml (each declaration quotes the
// signature it stands in for); behaviour is supplied by tests (`MLModel.standInLoader`,
// `MLModel(standIn:configuration:)`), never by real inference.
#if !canImport(CoreML)
import Foundation

/// Stand-in of `MLFeatureDescription`: `name`, `multiArrayConstraint`.
public final class MLFeatureDescription {
    public let name: String
    public let multiArrayConstraint: MLMultiArrayConstraint?
    init(name: String, shape: [Int]?, dataType: MLMultiArrayDataType = .float32) {
        self.name = name
        multiArrayConstraint = shape.map { MLMultiArrayConstraint(shape: $0, dataType: dataType) }
    }
}
#endif
