import Foundation
#if canImport(CoreML)
import CoreML
#endif

/// The shipped checkpoint, bundled with the package (`Resources/DefaultModel`, written by
/// `python -m smartposer.ios_bridge.resources`): call it as `SmartPoserKit.defaultModel()`.
///
/// On Apple platforms, when the bundle holds `SmartPoserStreamingStateless.mlmodelc` or `.mlpackage`
/// (the latter compiled once into the caches directory), a `CoreMLPoseModel` on the CPU; otherwise, and
/// on Linux, the pure-Swift `ReferencePoseModel` from the bundled `weights.json`.
public func defaultModel() throws -> PoseModel {
    #if canImport(CoreML)
    for ext in ["mlmodelc", "mlpackage"] {
        let url = DefaultModelResources.folder.appendingPathComponent("SmartPoserStreamingStateless." + ext)
        if FileManager.default.fileExists(atPath: url.path) { return try CoreMLPoseModel(url: url) }
    }
    #endif
    return try ReferencePoseModel.bundled()
}

extension ReferencePoseModel {
    /// The pure-Swift model of the bundled `weights.json` (the shipped checkpoint).
    public static func bundled() throws -> ReferencePoseModel {
        try ReferencePoseModel(url: DefaultModelResources.weights)
    }
}
