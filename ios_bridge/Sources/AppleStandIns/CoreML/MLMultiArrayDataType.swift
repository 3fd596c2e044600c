// Linux stand-in for the part of Core ML that CoreMLPoseModel and CompiledModelCache use. Compiled only
// where `import CoreML` is impossible, so an app on an Apple platform never sees it: there these names are
// Apple's. Signatures transcribed from developer.apple.com/documentation/coreml (each declaration quotes the
// signature it stands in for); behaviour is supplied by tests (`MLModel.standInLoader`,
// `MLModel(standIn:configuration:)`), never by real inference.
#if !canImport(CoreML)
import Foundation

/// Stand-in of Core ML's `MLMultiArrayDataType`.
public enum MLMultiArrayDataType: Int, Sendable {
    case float16 = 65552, float32 = 65568, float64 = 65600, int32 = 131104
    public static var double: MLMultiArrayDataType { .float64 }
    public static var float: MLMultiArrayDataType { .float32 }
}
#endif
