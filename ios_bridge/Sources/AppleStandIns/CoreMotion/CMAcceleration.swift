// Linux stand-in for the part of Core Motion that MotionSource uses. Compiled only where the
// phone/watch Core Motion is missing, so an app on iOS or watchOS never sees it. Signatures transcribed from
// developer.apple.com/documentation/coremotion; `standInDeliver` and the memberwise initialisers exist
// for tests only.
#if !canImport(Darwin)  // Linux and other non-Apple systems only: never beside the real framework
import Foundation

/// Stand-in of `CMAcceleration` (x, y, z in g).
public struct CMAcceleration: Sendable {
    public var x: Double, y: Double, z: Double
    public init() { x = 0; y = 0; z = 0 }
    public init(x: Double, y: Double, z: Double) { self.x = x; self.y = y; self.z = z }
}
#endif
