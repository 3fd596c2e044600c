#if (canImport(NearbyInteraction) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
import Foundation
#if canImport(NearbyInteraction) && (os(iOS) || os(watchOS))
import NearbyInteraction
#endif

extension UWBSample {
    /// One `NINearbyObject` reading at `timestamp`: `distance` (Float metres, nil when unavailable) as
    /// Double metres, nil kept as "no reading".
    public init(object: NINearbyObject, timestamp: Double) {
        self.init(timestamp: timestamp, distance: object.distance.map(Double.init))
    }
}
#endif
