// Linux stand-in for the part of Core ML that CoreMLPoseModel and CompiledModelCache use. Compiled only
// where `import CoreML` is impossible, so an app on an Apple platform never sees it: there these names are
// Apple's. Signatures transcribed from developer.apple.com/documentation/coreml (each declaration quotes the
// signature it stands in for); behaviour is supplied by tests (`MLModel.standInLoader`,
// `MLModel(standIn:configuration:)`), never by real inference.
#if !canImport(CoreML)
import Foundation

/// Stand-in of the `MLFeatureProvider` protocol.
public protocol MLFeatureProvider {
    /// `var featureNames: Set<String> { get }`
    var featureNames: Set<String> { get }
    /// `func featureValue(for featureName: String) -> MLFeatureValue?`
    func featureValue(for featureName: String) -> MLFeatureValue?
}
#endif
