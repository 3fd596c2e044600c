import Foundation

/// One 25 Hz frame: a phone sample with the watch sample nearest in time and the held UWB distance.
public struct AssembledFrame: Equatable, Sendable {
    public var t: Double
    public var phone: DeviceSample
    public var watch: DeviceSample
    /// watch sample time - frame time (NaN when no watch sample has arrived yet).
    public var watchDt: Double
    /// The held UWB distance in metres (NaN before the first reading).
    public var distance: Double
    /// Frame time - time of that reading (infinity before the first reading).
    public var uwbAge: Double
    public var watchStale: Bool
    public var uwbStale: Bool
    public var usable: Bool { !(watchStale || uwbStale) }
}
