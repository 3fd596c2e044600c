import Foundation

/// Pure-Swift SmartPoser (the reference runtime's maths), so the whole pipeline runs and is tested on Linux.
/// A stateless `WindowPoseModel`; `streaming()` makes it a `StreamingPoseModel` for `SmartPoserSession`.
/// Like runtime_ref, it computes only what frame `outputIndex` needs: the corrector and the pose network's
/// lower layers in full, the last layer forward over 0...index and backward over index..<T.
/// Sendable: immutable once loaded, so one instance may serve any number of sessions on any threads.
public final class ReferencePoseModel: WindowPoseModel, Sendable {
    public let window: Int
    public let outputIndex: Int
    let corrector: [(LSTMDirection, LSTMDirection)]
    let pose: [(LSTMDirection, LSTMDirection)]
    let corrHead: [Double], corrBias: Double
    let poseHead: [Double], poseBias: [Double]
    let config: WeightsBundle.Config

    public init(bundle b: WeightsBundle) throws {
        let c = b.config
        config = c
        window = c.window
        outputIndex = c.outputIndex
        func stack(_ prefix: String, _ H: Int, _ layers: Int) throws -> [(LSTMDirection, LSTMDirection)] {
            try (0..<layers).map { k in
                let nIn = k == 0 ? c.nFeatures : 2 * H
                return (try LSTMDirection(b, prefix, layer: k, reverse: false, hidden: H, nIn: nIn),
                        try LSTMDirection(b, prefix, layer: k, reverse: true, hidden: H, nIn: nIn))
            }
        }
        corrector = try stack("corrector", c.correctorHidden, c.correctorLayers)
        pose = try stack("pose", c.poseHidden, c.poseLayers)
        corrHead = try b.tensor("corrector.head.weight", [1, 2 * c.correctorHidden])
        corrBias = try b.tensor("corrector.head.bias", [1])[0]
        poseHead = try b.tensor("pose.head.weight", [c.nOutputs, 2 * c.poseHidden])
        poseBias = try b.tensor("pose.head.bias", [c.nOutputs])
    }

    public convenience init(url: URL) throws { try self.init(bundle: try WeightsBundle.load(url)) }

    private func bidirectional(_ x: [Double], _ layer: (LSTMDirection, LSTMDirection), T: Int) -> [Double] {
        let H = layer.0.hidden
        var out = [Double](repeating: 0, count: T * 2 * H)
        x.withUnsafeBufferPointer { xp in
            out.withUnsafeMutableBufferPointer { op in
                _ = layer.0.run(xp.baseAddress!, frames: Swift.Array(0..<T), out: op.baseAddress!, outStride: 2 * H, outOffset: 0)
                _ = layer.1.run(xp.baseAddress!, frames: Swift.Array((0..<T).reversed()), out: op.baseAddress!, outStride: 2 * H, outOffset: H)
            }
        }
        return out
    }

    public func predict(window w: ArraySlice<Double>) throws -> ModelOutput {
        let T = window, F = config.nFeatures
        guard w.count == T * F else { throw SmartPoserError.invalidSample(field: "window", index: nil, reason: "expected \(T * F) values, got \(w.count)") }
        var x = Swift.Array(w)
        var h = x
        for layer in corrector { h = bidirectional(h, layer, T: T) }
        let Hc = 2 * config.correctorHidden
        var distance = [Double](repeating: 0, count: T)
        for t in 0..<T {
            var acc = corrBias
            for k in 0..<Hc { acc += corrHead[k] * h[t * Hc + k] }
            distance[t] = acc
            x[t * F] = acc  // the corrected distance replaces the raw one
        }
        h = x
        for layer in pose.dropLast() { h = bidirectional(h, layer, T: T) }
        let last = pose[pose.count - 1]
        let i = outputIndex
        var fwd: [Double] = []
        var bwd: [Double] = []
        h.withUnsafeBufferPointer { hp in
            fwd = last.0.run(hp.baseAddress!, frames: Swift.Array(0...i), out: nil, outStride: 0, outOffset: 0)
            bwd = last.1.run(hp.baseAddress!, frames: Swift.Array((i..<T).reversed()), out: nil, outStride: 0, outOffset: 0)
        }
        let feat = fwd + bwd
        var joints = poseBias
        for r in 0..<config.nOutputs { for k in 0..<feat.count { joints[r] += poseHead[r * feat.count + k] * feat[k] } }
        return ((config.projectBones ?? 1) == 1 ? BoneProjection.project(joints) : joints, distance[i])
    }
}
