import Foundation
#if canImport(CoreML)
import CoreML
#endif

/// The shipped checkpoint, bundled with the package (`Resources/DefaultModel`, written by
/// `python tools/ios_resources.py`): call it as `SmartPoserKit.defaultModel()`.
///
/// On Apple platforms, a `CoreMLPoseModel` on the CPU from the bundled `.mlmodelc` or `.mlpackage` (the
/// latter compiled once into the caches directory): `SmartPoserStreaming` (stateful) on iOS 18 / macOS 15 /
/// watchOS 11 and later, `SmartPoserStreamingStateless` before; otherwise, and on Linux, the pure-Swift
/// `ReferencePoseModel` from the bundled `weights.json`, made streaming (`RollingWindowModel`).
public func defaultModel() throws -> StreamingPoseModel {
    #if canImport(CoreML)
    var names = ["SmartPoserStreamingStateless"]
    if Availability.statefulCoreML != nil { names.insert("SmartPoserStreaming", at: 0) }
    for name in names {
        for ext in ["mlmodelc", "mlpackage"] {
            let url = DefaultModelResources.folder.appendingPathComponent(name + "." + ext)
            if FileManager.default.fileExists(atPath: url.path) { return try CoreMLPoseModel(url: url) }
        }
    }
    #endif
    return try ReferencePoseModel.bundled().streaming()
}

extension ReferencePoseModel {
    /// The pure-Swift model of the bundled `weights.json` (the shipped checkpoint).
    public static func bundled() throws -> ReferencePoseModel {
        try ReferencePoseModel(url: DefaultModelResources.weights)
    }
}
