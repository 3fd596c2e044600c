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

public typealias PhoneSample = DeviceSample
public typealias WatchSample = DeviceSample

/// One Nearby Interaction reading: the phone-watch distance in metres, or nil when none was reported.
public struct UWBSample: Equatable, Codable, Sendable {
    public var timestamp: Double
    public var distance: Double?
    public init(timestamp: Double, distance: Double?) {
        self.timestamp = timestamp
        self.distance = distance
    }
}

func checkedTime(_ t: Double, stream: String, index: Int) throws -> Double {
    guard t.isFinite else { throw SmartPoserError.invalidSample(field: "\(stream).timestamp", index: index, reason: "not finite") }
    return t
}

func checkedVector(_ v: Vec3, field: String, index: Int?) throws -> Vec3 {
    guard v.isFinite else { throw SmartPoserError.invalidSample(field: field, index: index, reason: "contains NaN or inf") }
    return v
}
