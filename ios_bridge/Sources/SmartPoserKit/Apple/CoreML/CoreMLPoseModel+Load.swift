import Foundation
#if canImport(CoreML)
import CoreML
#endif

extension CoreMLPoseModel {
    /// `init(url:configuration:cache:)` off the caller's actor: compiling an `.mlpackage` and loading a model
    /// take long enough to stall a frame, so an app's main actor awaits this instead. A nonisolated async
    /// function runs on the generic executor (the Swift 6 language mode this package builds in), never on
    /// the caller's actor. The model comes back `sending`: the caller owns it, to hand to a session.
    public static func load(url: URL, configuration: sending MLModelConfiguration = CoreMLPoseModel.defaultConfiguration(),
                            cache: CompiledModelCache? = CompiledModelCache.standard) async throws -> sending CoreMLPoseModel {
        try CoreMLPoseModel(url: url, configuration: configuration, cache: cache)
    }
}
