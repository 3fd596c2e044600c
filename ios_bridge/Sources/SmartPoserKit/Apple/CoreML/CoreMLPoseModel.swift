import Foundation
#if canImport(CoreML)
import CoreML
#endif

/// Runs an exported streaming Core ML model: `SmartPoserStreaming` (stateful, iOS 18+ / macOS 15+) or
/// `SmartPoserStreamingStateless` (iOS 16/17: the 125-frame window travels in and out).
///
/// A `StreamingPoseModel`: the model keeps its own rolling window (a Core ML state, or the window passed in
/// and out), so push every frame once, in order (SmartPoserSession does), and `reset()` before a new stream.
///
/// On load the model's `com.smartposer.*` metadata must match this package's layout (window, rate, lag,
/// layout version) and its inputs and outputs must be the names and shapes of `ExportIO`; otherwise
/// `SmartPoserError.modelMismatch` is thrown. On Linux the same code compiles against a stand-in of
/// Core ML (Apple/StandIns) and is tested with fake models.
///
/// Not Sendable (its conformance is unavailable, below): the model's state (the `MLState` or the window) is
/// owned by one isolation domain, the session's. Inside a `SmartPoserTracker` every prediction runs on the
/// tracker's actor, off the caller's (an app's main actor).
public final class CoreMLPoseModel: StreamingPoseModel {
    public let window = Layout.window
    public let outputLag = Layout.outputLag
    /// The checked `com.smartposer.*` metadata.
    public let metadata: ModelMetadata
    /// True for the stateful model (its window is a Core ML state).
    public let isStateful: Bool
    /// The underlying Core ML model.
    public let model: MLModel
    private var state: AnyObject?  // MLState (iOS 18+)
    private var windowIn: MLMultiArray
    private var pushed = 0

    /// A fresh configuration with `computeUnits = .cpuOnly`: Core ML runs LSTMs on the CPU (BNNS) anyway,
    /// and CPU-only avoids a GPU / Neural Engine hand-off per 25 Hz frame. Pass your own to choose otherwise.
    public static func defaultConfiguration() -> MLModelConfiguration {
        let c = MLModelConfiguration()
        c.computeUnits = .cpuOnly
        return c
    }

    /// Load an exported model.
    ///
    /// - Parameters:
    ///   - url: a compiled `.mlmodelc`, or an `.mlpackage` / `.mlmodel`, which is compiled once per model
    ///     version into `cache` (the app's caches directory by default) and reused on later starts.
    ///   - configuration: copied, never modified; later changes to it do not affect this model.
    ///   - cache: where compiled models are kept; nil compiles into a temporary location every time.
    public convenience init(url: URL, configuration: MLModelConfiguration = CoreMLPoseModel.defaultConfiguration(),
                            cache: CompiledModelCache? = CompiledModelCache.standard) throws {
        let compiled: URL
        if url.pathExtension == "mlmodelc" {
            compiled = url
        } else if let cache {
            compiled = try cache.compiledModel(for: url)
        } else {
            compiled = try CompiledModelCache.coreMLCompile(url)
        }
        guard let own = configuration.copy() as? MLModelConfiguration else {
            throw SmartPoserError.modelMismatch("could not copy the model configuration")
        }
        let model: MLModel
        do { model = try MLModel(contentsOf: compiled, configuration: own) } catch { throw SmartPoserError.fromPlatform(error) }
        try self.init(model: model)
    }

    /// Wrap a model the app loaded itself; checks its metadata and I/O like `init(url:)`.
    public init(model: MLModel) throws {
        self.model = model
        let user = model.modelDescription.metadata[MLModelMetadataKey.creatorDefinedKey] as? [String: String] ?? [:]
        metadata = try ModelMetadata(creatorDefined: user)
        try metadata.check()
        let stateful = Availability.statefulCoreML?.isStateful(model) ?? false
        isStateful = stateful
        try Self.checkIO(model.modelDescription.inputDescriptionsByName, ExportIO.inputs(stateful: stateful), "input")
        try Self.checkIO(model.modelDescription.outputDescriptionsByName, ExportIO.outputs(stateful: stateful), "output")
        windowIn = try Self.zeroWindow()
        if stateful { state = Availability.statefulCoreML?.makeState(model) }
    }

    private static func checkIO(_ have: [String: MLFeatureDescription], _ want: [String: [Int]], _ kind: String) throws {
        for (name, shape) in want {
            guard let d = have[name] else {
                throw SmartPoserError.modelMismatch("no \(kind) '\(name)' (has \(have.keys.sorted())): not a SmartPoser streaming export")
            }
            if let c = d.multiArrayConstraint, !c.shape.isEmpty, c.shape.map({ $0.intValue }) != shape {
                throw SmartPoserError.modelMismatch("\(kind) '\(name)' has shape \(c.shape.map { $0.intValue }), expected \(shape)")
            }
        }
    }

    private static func zeroWindow() throws -> MLMultiArray {
        let a = try MLMultiArray(shape: ExportIO.windowShape.map { NSNumber(value: $0) }, dataType: .float32)
        for i in 0..<a.count { a[i] = 0 }  // zeros: the first frame then fills the window
        return a
    }

    /// Start a new stream: a fresh state (stateful) or an all-zero window (stateless).
    public func reset() {
        if isStateful { state = Availability.statefulCoreML?.makeState(model) }
        if let w = try? Self.zeroWindow() { windowIn = w }
        pushed = 0
    }

    /// Push frame n: runs the model on it (its window advances); returns the output of frame n - 5, nil for
    /// pushes 0-4 (the model's output then is of a warm-up copy of frame 0, as in `RollingWindow`).
    public func push(frame values: [Double]) throws -> ModelOutput? {
        let n = Layout.nFeatures
        guard values.count == n else {
            throw SmartPoserError.invalidSample(field: "frame", index: pushed, reason: "expected \(n) features, got \(values.count)")
        }
        let frame = try MLMultiArray(shape: ExportIO.frameShape.map { NSNumber(value: $0) }, dataType: .float32)
        for k in 0..<n { frame[[0, NSNumber(value: k)]] = NSNumber(value: values[k]) }
        var inputs: [String: Any] = [ExportIO.frame: MLFeatureValue(multiArray: frame)]
        if !isStateful { inputs[ExportIO.windowIn] = MLFeatureValue(multiArray: windowIn) }
        let provider = try MLDictionaryFeatureProvider(dictionary: inputs)
        var out: MLFeatureProvider?
        if isStateful, let support = Availability.statefulCoreML, let s = state {
            out = try support.prediction(model, from: provider, using: s)
        }
        if out == nil {
            let o = try model.prediction(from: provider)
            guard let next = o.featureValue(for: ExportIO.windowOut)?.multiArrayValue else {
                throw SmartPoserError.modelMismatch("stateless model returned no '\(ExportIO.windowOut)'")
            }
            windowIn = next
            out = o
        }
        guard let j = out?.featureValue(for: ExportIO.joints)?.multiArrayValue,
              let d = out?.featureValue(for: ExportIO.distance)?.multiArrayValue else {
            throw SmartPoserError.modelMismatch("model has no '\(ExportIO.joints)' / '\(ExportIO.distance)' outputs")
        }
        guard j.shape.map({ $0.intValue }) == ExportIO.jointsShape, d.shape.map({ $0.intValue }) == ExportIO.distanceShape else {
            throw SmartPoserError.modelMismatch("outputs have shapes \(j.shape) / \(d.shape), expected \(ExportIO.jointsShape) / \(ExportIO.distanceShape)")
        }
        // read through the arrays' strides: Core ML may return non-contiguous outputs
        let joints = (0..<Layout.nOutputs).map { j[[0, NSNumber(value: $0)]].doubleValue }
        pushed += 1
        return pushed > outputLag ? (joints, d[[0]].doubleValue) : nil
    }
}

/// The Core ML state must stay in one isolation domain: predictions that read and write it cannot overlap.
@available(*, unavailable, message: "a CoreMLPoseModel's Core ML state belongs to one isolation domain (its session's)")
extension CoreMLPoseModel: Sendable {}
