import Foundation

/// What an app needs from a model: the pose of window index `outputIndex` (frame n-5) of a full window.
public protocol PoseModel {
    /// window: (125 x 25) row-major feature frames, oldest first. Returns 9 joint values (arm-span units)
    /// and the corrected distance (arm-span units) of frame `outputIndex`.
    func predict(window: ArraySlice<Double>) throws -> (joints: [Double], distance: Double)
    var window: Int { get }
    var outputIndex: Int { get }
}

/// The weights bundle as JSON (`python -m ios_bridge.fixtures` / `smartposer fixtures` writes it from the
/// same arrays as runtime_ref's weights.npz; torch's parameter names).
public struct WeightsBundle: Decodable {
    public struct Config: Decodable, Equatable {
        public var n_features: Int, corrector_hidden: Int, corrector_layers: Int, pose_hidden: Int, pose_layers: Int
        public var n_outputs: Int, window: Int, output_index: Int, layout_version: Int
    }
    public struct Array: Decodable { public var shape: [Int]; public var data: [Double] }
    public var format: String
    public var format_version: Int
    public var config: Config
    public var source_sha256: String
    public var arrays: [String: Array]

    public static func load(_ url: URL) throws -> WeightsBundle {
        let data: Data
        do { data = try Data(contentsOf: url) } catch { throw SmartPoserError.weights("\(url.path): cannot read (\(error.localizedDescription))") }
        let bundle: WeightsBundle
        do { bundle = try JSONDecoder().decode(WeightsBundle.self, from: data) } catch {
            throw SmartPoserError.weights("\(url.path): not a SmartPoser weights JSON (\(error))")
        }
        guard bundle.format == "smartposer-weights-json", bundle.format_version == 1 else {
            throw SmartPoserError.weights("\(url.path): format \(bundle.format) v\(bundle.format_version), expected smartposer-weights-json v1")
        }
        guard bundle.config.layout_version == Layout.version, bundle.config.window == Layout.window,
              bundle.config.output_index == Layout.outputIndex, bundle.config.n_features == Layout.nFeatures else {
            throw SmartPoserError.modelMismatch("\(url.path): layout v\(bundle.config.layout_version), window \(bundle.config.window), "
                + "output index \(bundle.config.output_index); this package uses v\(Layout.version), \(Layout.window), \(Layout.outputIndex)")
        }
        return bundle
    }

    func tensor(_ name: String, _ shape: [Int]) throws -> [Double] {
        guard let a = arrays[name] else { throw SmartPoserError.weights("missing weight \(name)") }
        guard a.shape == shape, a.data.count == shape.reduce(1, *) else {
            throw SmartPoserError.weights("weight \(name): shape \(a.shape), expected \(shape)")
        }
        return a.data
    }
}

/// One direction of one LSTM layer, torch's layout (gates i, f, g, o stacked in rows).
struct LSTMDirection {
    let hidden: Int, nIn: Int
    let wih: [Double], whh: [Double], bias: [Double]

    init(_ b: WeightsBundle, _ prefix: String, layer: Int, reverse: Bool, hidden: Int, nIn: Int) throws {
        let s = "_l\(layer)" + (reverse ? "_reverse" : "")
        self.hidden = hidden
        self.nIn = nIn
        wih = try b.tensor("\(prefix).lstm.weight_ih\(s)", [4 * hidden, nIn])
        whh = try b.tensor("\(prefix).lstm.weight_hh\(s)", [4 * hidden, hidden])
        let bih = try b.tensor("\(prefix).lstm.bias_ih\(s)", [4 * hidden])
        let bhh = try b.tensor("\(prefix).lstm.bias_hh\(s)", [4 * hidden])
        bias = zip(bih, bhh).map(+)
    }

    /// Run over `frames` (in the order given) of x (T x nIn); writes h of each visited frame into
    /// out[frame * outStride + outOffset ..< + hidden] when out is given; returns the last h.
    func run(_ x: UnsafePointer<Double>, frames: [Int], out: UnsafeMutablePointer<Double>?, outStride: Int, outOffset: Int) -> [Double] {
        let H = hidden, G = 4 * hidden, nIn = self.nIn
        var result = [Double](repeating: 0, count: H)
        // one scratch buffer: h | c | gates; unchecked pointers in the hot loop
        let scratch = UnsafeMutablePointer<Double>.allocate(capacity: 2 * H + G)
        defer { scratch.deallocate() }
        scratch.initialize(repeating: 0, count: 2 * H + G)
        let h = scratch, c = scratch + H, g = scratch + 2 * H
        wih.withUnsafeBufferPointer { wiBuf in
            whh.withUnsafeBufferPointer { whBuf in
                bias.withUnsafeBufferPointer { bBuf in
                    let wi = wiBuf.baseAddress!, wh = whBuf.baseAddress!, bb = bBuf.baseAddress!
                    for t in frames {
                        let xt = x + t * nIn
                        for r in 0..<G {
                            var acc = bb[r]
                            let wir = wi + r * nIn
                            for k in 0..<nIn { acc += wir[k] * xt[k] }
                            let whr = wh + r * H
                            for k in 0..<H { acc += whr[k] * h[k] }
                            g[r] = acc
                        }
                        // sigmoid(v) = 1 / (1 + e^-v) and tanh(v) = 2 / (1 + e^-2v) - 1: one exp each (exp is
                        // several times cheaper than tanh in libm, and this loop is the model's cost)
                        for j in 0..<H {
                            let i = 1 / (1 + exp(-g[j]))
                            let f = 1 / (1 + exp(-g[H + j]))
                            let z = 2 / (1 + exp(-2 * g[2 * H + j])) - 1
                            let o = 1 / (1 + exp(-g[3 * H + j]))
                            c[j] = f * c[j] + i * z
                            h[j] = o * (2 / (1 + exp(-2 * c[j])) - 1)
                        }
                        if let out = out { for j in 0..<H { out[t * outStride + outOffset + j] = h[j] } }
                    }
                }
            }
        }
        for j in 0..<H { result[j] = h[j] }
        return result
    }
}

/// Pure-Swift SmartPoser (the reference runtime's maths), so the whole pipeline runs and is tested on Linux.
/// Like runtime_ref, it computes only what frame `outputIndex` needs: the corrector and the pose network's
/// lower layers in full, the last layer forward over 0...index and backward over index..<T.
public final class ReferencePoseModel: PoseModel {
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
        outputIndex = c.output_index
        func stack(_ prefix: String, _ H: Int, _ layers: Int) throws -> [(LSTMDirection, LSTMDirection)] {
            try (0..<layers).map { k in
                let nIn = k == 0 ? c.n_features : 2 * H
                return (try LSTMDirection(b, prefix, layer: k, reverse: false, hidden: H, nIn: nIn),
                        try LSTMDirection(b, prefix, layer: k, reverse: true, hidden: H, nIn: nIn))
            }
        }
        corrector = try stack("corrector", c.corrector_hidden, c.corrector_layers)
        pose = try stack("pose", c.pose_hidden, c.pose_layers)
        corrHead = try b.tensor("corrector.head.weight", [1, 2 * c.corrector_hidden])
        corrBias = try b.tensor("corrector.head.bias", [1])[0]
        poseHead = try b.tensor("pose.head.weight", [c.n_outputs, 2 * c.pose_hidden])
        poseBias = try b.tensor("pose.head.bias", [c.n_outputs])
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

    public func predict(window w: ArraySlice<Double>) throws -> (joints: [Double], distance: Double) {
        let T = window, F = config.n_features
        guard w.count == T * F else { throw SmartPoserError.invalidSample(field: "window", index: nil, reason: "expected \(T * F) values, got \(w.count)") }
        var x = Swift.Array(w)
        var h = x
        for layer in corrector { h = bidirectional(h, layer, T: T) }
        let Hc = 2 * config.corrector_hidden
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
        for r in 0..<config.n_outputs { for k in 0..<feat.count { joints[r] += poseHead[r * feat.count + k] * feat[k] } }
        return (joints, distance[i])
    }
}
