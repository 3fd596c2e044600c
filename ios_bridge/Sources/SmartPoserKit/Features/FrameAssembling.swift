/// The assembly stage: three raw streams in (phone 25 Hz, watch late and jittered, UWB ~5 Hz), 25 Hz
/// frames out. `FrameAssembler` is the implementation (runtime_ref/assembler.py's rules).
public protocol FrameAssembling {
    /// A phone sample; returns the frames it completed.
    mutating func push(phone: PhoneSample) throws -> [AssembledFrame]
    /// A watch sample (may arrive late or out of order); returns the frames it completed.
    mutating func push(watch: WatchSample) throws -> [AssembledFrame]
    /// A UWB reading (nil distance = no reading); returns the frames it completed.
    mutating func push(uwb: UWBSample) throws -> [AssembledFrame]
    /// Every waiting frame, with what has arrived (end of a stream).
    mutating func flush() -> [AssembledFrame]
    /// Forget every sample (a new stream), keeping the configuration (limits).
    mutating func reset()
}
