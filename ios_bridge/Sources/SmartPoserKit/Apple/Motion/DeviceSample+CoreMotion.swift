#if (canImport(CoreMotion) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
import Foundation
#if canImport(CoreMotion) && (os(iOS) || os(watchOS))
import CoreMotion
#endif

extension DeviceSample {
    /// One `CMDeviceMotion` as a sample: `attitude.quaternion` in CMQuaternion order (x, y, z, w; device ->
    /// the device's reference frame), `userAcceleration` in g in the device frame (gravity removed), and
    /// the motion's `timestamp` (seconds since boot, the clock of `ProcessInfo.systemUptime`). The g ->
    /// m/s^2 conversion is `DeviceSample.userAcceleration`, the one place it happens.
    public init(motion m: CMDeviceMotion) {
        let q = m.attitude.quaternion
        let a = m.userAcceleration
        self.init(timestamp: m.timestamp, attitude: Quaternion(x: q.x, y: q.y, z: q.z, w: q.w), userAccelerationG: Vec3(a.x, a.y, a.z))
    }
}
#endif
