/// The session's bookkeeping of the frames pushed into the model, as runtime_ref's `StreamingPoser`: frame
/// n's pose comes out at push n + lag; this says which frame that is, its timestamp, and whether the window
/// is past its warm-up (`ready`). A silence longer than `SessionLimits.maxGap` between frames restarts the
/// warm-up (the caller resets the model); frame indices keep counting.
struct FrameClock {
    let window: Int
    let lag: Int
    private var stamps: [Double]
    private(set) var count = 0
    private var sinceStart = 0
    private var last: Double?

    init(window: Int, lag: Int) {
        self.window = window
        self.lag = lag
        stamps = [Double](repeating: .nan, count: lag + 1)
    }

    mutating func reset() {
        count = 0
        sinceStart = 0
        last = nil
    }

    /// True when a frame at `t` restarts the warm-up: more than `SessionLimits.maxGap` after the previous one.
    func restarts(at t: Double) -> Bool {
        guard sinceStart > 0, let last else { return false }
        return t - last > SessionLimits.maxGap
    }

    /// Record a frame at `timestamp` (after the model took it); returns (frame index n - lag, its
    /// timestamp, ready) once that frame exists in the current warm-up.
    mutating func push(timestamp: Double, restart: Bool) -> (index: Int, timestamp: Double, ready: Bool)? {
        if restart { sinceStart = 0 }
        let n = count
        stamps[n % (lag + 1)] = timestamp
        count += 1
        sinceStart += 1
        last = timestamp
        let k = sinceStart - 1  // pushes since the warm-up (re)started
        guard k >= lag else { return nil }
        return (n - lag, stamps[(n - lag) % (lag + 1)], k >= window - 1)
    }
}
