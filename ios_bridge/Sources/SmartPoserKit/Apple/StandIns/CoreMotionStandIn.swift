// Linux (and macOS) stand-in for the part of Core Motion that MotionSource uses. Compiled only where the
// phone/watch Core Motion is missing, so an app on iOS or watchOS never sees it. Signatures transcribed from
// developer.apple.com/documentation/coremotion; `standInDeliver` and the memberwise initialisers exist
// for tests only.
#if !(canImport(CoreMotion) && (os(iOS) || os(watchOS)))
import Foundation

/// Stand-in of `CMQuaternion` (x, y, z, w; `q.x*i + q.y*j + q.z*k + q.w`).
public struct CMQuaternion {
    public var x: Double, y: Double, z: Double, w: Double
    public init() { x = 0; y = 0; z = 0; w = 1 }
    public init(x: Double, y: Double, z: Double, w: Double) { self.x = x; self.y = y; self.z = z; self.w = w }
}

/// Stand-in of `CMAcceleration` (x, y, z in g).
public struct CMAcceleration {
    public var x: Double, y: Double, z: Double
    public init() { x = 0; y = 0; z = 0 }
    public init(x: Double, y: Double, z: Double) { self.x = x; self.y = y; self.z = z }
}

/// Stand-in of `CMAttitude`: `var quaternion: CMQuaternion { get }`.
public final class CMAttitude {
    public let quaternion: CMQuaternion
    init(quaternion: CMQuaternion) { self.quaternion = quaternion }
}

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

/// Stand-in of `CMDeviceMotionHandler`: `(CMDeviceMotion?, Error?) -> Void`.
public typealias CMDeviceMotionHandler = (CMDeviceMotion?, Error?) -> Void

/// Stand-in of `CMAttitudeReferenceFrame`.
public struct CMAttitudeReferenceFrame: OptionSet {
    public let rawValue: UInt
    public init(rawValue: UInt) { self.rawValue = rawValue }
    public static let xArbitraryZVertical = CMAttitudeReferenceFrame(rawValue: 1 << 0)
    public static let xArbitraryCorrectedZVertical = CMAttitudeReferenceFrame(rawValue: 1 << 1)
    public static let xMagneticNorthZVertical = CMAttitudeReferenceFrame(rawValue: 1 << 2)
    public static let xTrueNorthZVertical = CMAttitudeReferenceFrame(rawValue: 1 << 3)
}

/// Stand-in of `CMMotionManager`: `deviceMotionUpdateInterval`,
/// `startDeviceMotionUpdates(using:to:withHandler:)`, `stopDeviceMotionUpdates()`.
public final class CMMotionManager {
    public var deviceMotionUpdateInterval: TimeInterval = 0.01
    private(set) var handler: CMDeviceMotionHandler?
    private(set) var referenceFrame: CMAttitudeReferenceFrame?

    public init() {}

    public func startDeviceMotionUpdates(using referenceFrame: CMAttitudeReferenceFrame, to queue: OperationQueue,
                                         withHandler handler: @escaping CMDeviceMotionHandler) {
        self.referenceFrame = referenceFrame
        self.handler = handler
    }

    public func stopDeviceMotionUpdates() { handler = nil }

    /// Tests: deliver one update to the running handler, synchronously.
    func standInDeliver(_ motion: CMDeviceMotion?) { handler?(motion, nil) }
}
#endif
