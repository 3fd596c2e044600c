// Linux stand-in for the part of Core Motion that MotionSource uses. Compiled only where the
// phone/watch Core Motion is missing, so an app on iOS or watchOS never sees it. Signatures transcribed from
// developer.apple.com/documentation/coremotion; `standInDeliver` and the memberwise initialisers exist
// for tests only.
#if !canImport(Darwin)  // Linux and other non-Apple systems only: never beside the real framework
import Foundation

/// Stand-in of `CMDeviceMotion`: `attitude`, `userAcceleration`, and `timestamp` (from `CMLogItem`).
public final class CMDeviceMotion {
    public let timestamp: TimeInterval
    public let attitude: CMAttitude
    public let userAcceleration: CMAcceleration
    init(timestamp: TimeInterval, quaternion: CMQuaternion, userAcceleration: CMAcceleration) {
        self.timestamp = timestamp
        attitude = CMAttitude(quaternion: quaternion)
        self.userAcceleration = userAcceleration
    }
}
#endif
