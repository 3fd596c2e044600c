/// The counters of one `SmartPoserSession`, those of runtime_ref's `SessionStats`: every pushed sample is
/// counted once, `accepted` or `dropped[reason]` (a sample dropped after it was accepted moves from the one
/// to the other).
public struct SessionStats: Equatable, Sendable {
    public var accepted = 0
    public var dropped: [DropReason: Int] = [:]
    /// Assembled frames whose watch or UWB data was stale (not pushed into the model).
    public var staleFrames = 0
    /// Frames whose calibration, features or model step was refused.
    public var refusedFrames = 0
    public var calibrationsFailed = 0
    public var poses = 0

    public init() {}

    /// Every dropped sample.
    public var droppedTotal: Int { dropped.values.reduce(0, +) }

    /// The count of one reason (0 when none).
    public func dropped(_ reason: DropReason) -> Int { dropped[reason] ?? 0 }
}
