/// The counters of one `SmartPoserSession`, those of runtime_ref's `SessionStats`: every pushed sample is
/// counted once, `accepted` or `dropped[reason]` (a sample dropped after it was accepted moves from the one
/// to the other). runtime_ref's `SessionStats.to_dict()` keeps the counters both twins have (the conformance
/// fixture compares them); `calibrationError` and `calibrationOutliers` are its `to_full_dict()` extras.
public struct SessionStats: Equatable, Sendable {
    public var accepted = 0
    public var dropped: [DropReason: Int] = [:]
    /// Assembled frames whose watch or UWB data was stale (not pushed into the model).
    public var staleFrames = 0
    /// Frames whose calibration, features or model step was refused.
    public var refusedFrames = 0
    public var calibrationsFailed = 0
    /// Why the last calibration failed (its `calibrationPhase` is the one to repeat); nil once one succeeded.
    public var calibrationError: SmartPoserError?
    /// Samples the calibrations that succeeded left out, by phase and device.
    public var calibrationOutliers = CalibrationOutliers()
    public var poses = 0

    public init() {}

    /// Every dropped sample.
    public var droppedTotal: Int { dropped.values.reduce(0, +) }

    /// The count of one reason (0 when none).
    public func dropped(_ reason: DropReason) -> Int { dropped[reason] ?? 0 }
}
