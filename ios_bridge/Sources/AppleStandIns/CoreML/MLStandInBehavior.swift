// Linux stand-in for the part of Core ML that CoreMLPoseModel and CompiledModelCache use. Compiled only
// where `import CoreML` is impossible, so an app on an Apple platform never sees it: there these names are
// Apple's. Signatures transcribed from developer.apple.com/documentation/coreml (each declaration quotes the
// signature it stands in for); behaviour is supplied by tests (`MLModel.standInLoader`,
// `MLModel(standIn:configuration:)`), never by real inference.
#if !canImport(CoreML)
import Foundation

/// What a stand-in model does: its description and its prediction (tests supply it).
struct MLStandInBehavior {
    var description: MLModelDescription
    var predict: (MLFeatureProvider, MLState?) throws -> MLFeatureProvider
}
#endif
