// Linux stand-in for the part of Core ML that CoreMLPoseModel and CompiledModelCache use. Compiled only
// where `import CoreML` is impossible, so an app on an Apple platform never sees it: there these names are
// Apple's. Signatures transcribed from developer.apple.com/documentation/coreml (each declaration quotes the
// signature it stands in for); behaviour is supplied by tests (`MLModel.standInLoader`,
// `MLModel(standIn:configuration:)`), never by real inference.
#if !canImport(CoreML)
import Foundation
import Synchronization

/// Stand-in of `MLModel`: `init(contentsOf:configuration:)`, `modelDescription`, `configuration`,
/// `prediction(from:)`, `prediction(from:using:)`, `makeState()`, `compileModel(at:)`.
public final class MLModel {
    public let modelDescription: MLModelDescription
    /// `var configuration: MLModelConfiguration { get }`
    public let configuration: MLModelConfiguration
    let behavior: MLStandInBehavior

    /// How `init(contentsOf:configuration:)` makes a model on this platform (tests set it; nil = unavailable).
    /// Kept in a `Mutex`: a test may set it while another thread loads a model.
    static var standInLoader: (@Sendable (URL, MLModelConfiguration) throws -> MLStandInBehavior)? {
        get { loader.withLock { $0 } }
        set { loader.withLock { $0 = newValue } }
    }
    private static let loader = Mutex<(@Sendable (URL, MLModelConfiguration) throws -> MLStandInBehavior)?>(nil)

    init(standIn behavior: MLStandInBehavior, configuration: MLModelConfiguration = MLModelConfiguration()) {
        self.behavior = behavior
        modelDescription = behavior.description
        self.configuration = configuration
    }

    /// `convenience init(contentsOf url: URL, configuration: MLModelConfiguration) throws`
    public convenience init(contentsOf url: URL, configuration: MLModelConfiguration) throws {
        guard let load = MLModel.standInLoader else {
            throw StandInError.unavailable("Core ML: cannot load \(url.lastPathComponent)")
        }
        self.init(standIn: try load(url, configuration), configuration: configuration)
    }

    /// `func prediction(from input: any MLFeatureProvider) throws -> any MLFeatureProvider`
    public func prediction(from input: MLFeatureProvider) throws -> MLFeatureProvider { try behavior.predict(input, nil) }

    /// `func prediction(from inputFeatures: any MLFeatureProvider, using state: MLState) throws -> any MLFeatureProvider`
    public func prediction(from inputFeatures: MLFeatureProvider, using state: MLState) throws -> MLFeatureProvider {
        try behavior.predict(inputFeatures, state)
    }

    /// `func makeState() -> MLState`: zero-filled buffers of `stateDescriptionsByName`.
    public func makeState() -> MLState {
        var buffers: [String: MLMultiArray] = [:]
        for (name, d) in modelDescription.stateDescriptionsByName {
            if let c = d.multiArrayConstraint, let a = try? MLMultiArray(shape: c.shape, dataType: c.dataType) { buffers[name] = a }
        }
        return MLState(buffers: buffers)
    }

    /// `class func compileModel(at modelURL: URL) throws -> URL`: not possible off Apple platforms.
    public class func compileModel(at modelURL: URL) throws -> URL {
        throw StandInError.unavailable("Core ML: cannot compile \(modelURL.lastPathComponent)")
    }
}
#endif
