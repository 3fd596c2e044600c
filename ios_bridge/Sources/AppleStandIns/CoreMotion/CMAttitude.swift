// Linux stand-in for the part of Core Motion that MotionSource uses. Compiled only where the
// phone/watch Core Motion is missing, so an app on iOS or watchOS never sees it. Signatures transcribed from
// developer.apple.com/documentation/coremotion; `standInDeliver` and the memberwise initialisers exist
// for tests only.
#if !canImport(Darwin)  // Linux and other non-Apple systems only: never beside the real framework
import Foundation

/// Stand-in of `CMAttitude`: `var quaternion: CMQuaternion { get }`.
public final class CMAttitude {
    public let quaternion: CMQuaternion
    init(quaternion: CMQuaternion) { self.quaternion = quaternion }
}
#endif
