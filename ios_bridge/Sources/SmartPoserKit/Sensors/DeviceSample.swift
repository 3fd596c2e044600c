import Foundation

/// One Core Motion sample of the phone or the watch, as CMDeviceMotion reports it.
public struct DeviceSample: Equatable, Codable, Sendable {
    /// Seconds, on the clock shared by all three streams.
    public var timestamp: Double
    /// CMDeviceMotion.attitude.quaternion: device -> the device's own reference frame (z vertical).
    public var attitude: Quaternion
    /// CMDeviceMotion.userAcceleration, device frame, in g (gravity removed).
    public var userAccelerationG: Vec3

    public init(timestamp: Double, attitude: Quaternion, userAccelerationG: Vec3) {
        self.timestamp = timestamp
        self.attitude = attitude
        self.userAccelerationG = userAccelerationG
    }

    /// User acceleration in m/s^2: the one place where Core Motion's g becomes SI units.
    public var userAcceleration: Vec3 { userAccelerationG * Layout.gravity }
}

/// A phone sample (the pocket device).
public typealias PhoneSample = DeviceSample
/// A watch sample (the wrist device).
public typealias WatchSample = DeviceSample
