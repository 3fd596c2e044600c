import Foundation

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
