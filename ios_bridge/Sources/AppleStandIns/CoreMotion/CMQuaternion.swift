// Linux stand-in for the part of Core Motion that MotionSource uses. Compiled only where the
// phone/watch Core Motion is missing, so an app on iOS or watchOS never sees it. Signatures transcribed from
// developer.apple.com/documentation/coremotion; `standInDeliver` and the memberwise initialisers exist
// for tests only.
#if !canImport(Darwin)  // Linux and other non-Apple systems only: never beside the real framework
import Foundation

/// Stand-in of `CMQuaternion` (x, y, z, w; `q.x*i + q.y*j + q.z*k + q.w`).
public struct CMQuaternion: Sendable {
    public var x: Double, y: Double, z: Double, w: Double
    public init() { x = 0; y = 0; z = 0; w = 1 }
    public init(x: Double, y: Double, z: Double, w: Double) { self.x = x; self.y = y; self.z = z; self.w = w }
}
#endif
