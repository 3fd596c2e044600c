import Foundation

/// One Nearby Interaction reading: the phone-watch distance in metres, or nil when none was reported.
public struct UWBSample: Equatable, Codable, Sendable {
    /// Seconds, on the clock shared by all three streams.
    public var timestamp: Double
    /// Metres; nil (or NaN) when the framework reported none.
    public var distance: Double?

    public init(timestamp: Double, distance: Double?) {
        self.timestamp = timestamp
        self.distance = distance
    }
}
