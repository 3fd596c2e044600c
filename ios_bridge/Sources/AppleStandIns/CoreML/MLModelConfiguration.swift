// Linux stand-in for the part of Core ML that CoreMLPoseModel and CompiledModelCache use. Compiled only
// where `import CoreML` is impossible, so an app on an Apple platform never sees it: there these names are
// Apple's. Signatures transcribed from developer.apple.com/documentation/coreml (each declaration quotes the
// signature it stands in for); behaviour is supplied by tests (`MLModel.standInLoader`,
// `MLModel(standIn:configuration:)`), never by real inference.
#if !canImport(CoreML)
import Foundation

/// Stand-in of `MLModelConfiguration` (an NSObject with NSCopying, as Apple's): `computeUnits`.
public final class MLModelConfiguration: NSObject, NSCopying {
    /// `var computeUnits: MLComputeUnits { get set }` (Apple's default: `.all`).
    public var computeUnits: MLComputeUnits = .all

    public override init() { super.init() }

    public func copy(with zone: NSZone? = nil) -> Any {
        let c = MLModelConfiguration()
        c.computeUnits = computeUnits
        return c
    }
}
#endif
