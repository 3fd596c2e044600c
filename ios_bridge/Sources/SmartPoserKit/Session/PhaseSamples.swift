/// The still or T-pose samples of one device kept for calibration: the latest `SessionLimits.maxPhaseSamples`.
struct PhaseSamples {
    private(set) var samples: [DeviceSample] = []

    mutating func append(_ s: DeviceSample) {
        if samples.count >= SessionLimits.maxPhaseSamples { samples.removeFirst() }
        samples.append(s)
    }

    /// Forget them (the phase failed and must be repeated).
    mutating func removeAll() { samples.removeAll() }
}
