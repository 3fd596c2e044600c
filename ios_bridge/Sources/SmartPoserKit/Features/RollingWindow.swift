import Foundation

/// The 125-frame ring buffer with runtime_ref.StreamingPoser's warm-up: the first frame fills the whole
/// window; pushes 0-4 give no pose (frame n-5 does not exist yet); `ready` from push 124 on.
public struct RollingWindow: Sendable {
    public let window: Int
    public let lag: Int
    private var buffer: [Double]  // 2 x window frames, so the current window is one contiguous slice
    private var stamps: [Double]
    private var head = 0
    public private(set) var count = 0

    public init(window: Int = Layout.window, lag: Int = Layout.outputLag) {
        self.window = window
        self.lag = lag
        buffer = [Double](repeating: 0, count: 2 * window * Layout.nFeatures)
        stamps = [Double](repeating: .nan, count: window)
    }

    public mutating func reset() { count = 0; head = 0 }

    /// Add a frame; returns (frame index n-5, its timestamp, ready) once frame n-5 exists.
    public mutating func push(_ frame: [Double], timestamp: Double) throws -> (index: Int, timestamp: Double, ready: Bool)? {
        guard frame.count == Layout.nFeatures else {
            throw SmartPoserError.invalidSample(field: "frame", index: count, reason: "expected \(Layout.nFeatures) features, got \(frame.count)")
        }
        guard frame.allSatisfy({ $0.isFinite }) else { throw SmartPoserError.invalidSample(field: "frame", index: count, reason: "contains NaN or inf") }
        let n = Layout.nFeatures
        if count == 0 {
            for k in 0..<(2 * window) { buffer.replaceSubrange(k * n..<(k + 1) * n, with: frame) }
            stamps = [Double](repeating: timestamp, count: window)
            head = 0
        } else {
            head = (head + 1) % window
            let slot = (head + window - 1) % window
            buffer.replaceSubrange(slot * n..<(slot + 1) * n, with: frame)
            buffer.replaceSubrange((slot + window) * n..<(slot + window + 1) * n, with: frame)
            stamps[slot] = timestamp
        }
        let pushed = count
        count += 1
        guard pushed >= lag else { return nil }
        return (pushed - lag, stamps[(head + window - 1 - lag) % window], pushed >= window - 1)
    }

    /// The current window, oldest first, (window x 25) row-major.
    public var current: ArraySlice<Double> { buffer[head * Layout.nFeatures..<(head + window) * Layout.nFeatures] }
}
