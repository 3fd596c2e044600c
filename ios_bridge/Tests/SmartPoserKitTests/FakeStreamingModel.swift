#if !canImport(CoreML)
import Foundation

@testable import SmartPoserKit
#if os(Linux)
@testable import AppleStandIns
#endif

/// A fake exported streaming model behind the Core ML stand-in. It keeps the 125-frame window the way the
/// export does (zeros = empty: the first frame fills it; then shift and append the new frame) and
/// "predicts" window frame 119's first 9 features as the joints and its feature 0 as the distance, so
/// every output says which frame the adapter's window held. It records every call's inputs.
final class FakeStreamingModel {
    let stateful: Bool
    var creatorDefined: [String: String] = FakeStreamingModel.exportMetadata()
    var inputs: [String: [Int]]
    var outputs: [String: [Int]]
    private(set) var calls: [[String: MLMultiArray]] = []
    private(set) var returnedWindows: [MLMultiArray] = []
    /// When set, each prediction notes whether it ran on the main thread.
    var onMainThread: Locked<[Bool]>?

    init(stateful: Bool) {
        self.stateful = stateful
        inputs = ExportIO.inputs(stateful: stateful)
        outputs = ExportIO.outputs(stateful: stateful)
    }

    /// The `com.smartposer.*` keys `smartposer export` writes (layout_metadata + toolkit version).
    static func exportMetadata() -> [String: String] {
        [Layout.metadataKeyLayoutVersion: "1", Layout.metadataKeyWindow: "125", Layout.metadataKeyRate: "25",
         Layout.metadataKeyOutputLag: "5", Layout.metadataKeyOutputIndex: "119", Layout.metadataKeyToolkitVersion: "0.9.0",
         Layout.metadataPrefix + "n_features": "25"]
    }

    var behavior: MLStandInBehavior {
        let states = ExportIO.states(stateful: stateful)
        let description = MLModelDescription(creatorDefined: creatorDefined, inputs: inputs, outputs: outputs, states: states)
        return MLStandInBehavior(description: description) { provider, state in try self.predict(provider, state) }
    }

    func model(configuration: MLModelConfiguration = MLModelConfiguration()) -> MLModel {
        MLModel(standIn: behavior, configuration: configuration)
    }

    private func predict(_ provider: MLFeatureProvider, _ state: MLState?) throws -> MLFeatureProvider {
        var seen: [String: MLMultiArray] = [:]
        for name in provider.featureNames { seen[name] = provider.featureValue(for: name)?.multiArrayValue }
        calls.append(seen)
        onMainThread?.withLock { $0.append(Thread.isMainThread) }
        guard let frame = seen[ExportIO.frame] else { throw SmartPoserError.modelMismatch("fake: no frame") }
        let T = Layout.window, F = Layout.nFeatures
        let source: MLMultiArray?
        if stateful {
            guard let s = state else { throw SmartPoserError.modelMismatch("fake stateful model called without a state") }
            source = s.buffers[ExportIO.stateWindow]
        } else {
            source = seen[ExportIO.windowIn]
        }
        guard let old = source else { throw SmartPoserError.modelMismatch("fake: no window") }
        let f = (0..<F).map { frame[$0].doubleValue }
        var w = (0..<(T * F)).map { old[$0].doubleValue }
        if w.allSatisfy({ $0 == 0 }) {
            w = (0..<T).flatMap { _ in f }
        } else {
            w = Array(w[F...]) + f
        }
        let next = try MLMultiArray(shape: ExportIO.windowShape.map { NSNumber(value: $0) }, dataType: .float32)
        for i in 0..<(T * F) { next[i] = NSNumber(value: w[i]) }
        if stateful { state?.buffers[ExportIO.stateWindow] = next }
        let joints = try MLMultiArray(shape: ExportIO.jointsShape.map { NSNumber(value: $0) }, dataType: .float32)
        let row = Layout.outputIndex * F
        for k in 0..<Layout.nOutputs { joints[k] = NSNumber(value: w[row + k]) }
        let distance = try MLMultiArray(shape: [1], dataType: .float32)
        distance[0] = NSNumber(value: w[row])
        var out: [String: Any] = [ExportIO.joints: joints, ExportIO.distance: distance]
        if !stateful {
            out[ExportIO.windowOut] = next
            returnedWindows.append(next)
        }
        return try MLDictionaryFeatureProvider(dictionary: out)
    }
}
#endif
