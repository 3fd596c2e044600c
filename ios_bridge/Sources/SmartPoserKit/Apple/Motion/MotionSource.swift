#if (canImport(CoreMotion) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
import Foundation
#if canImport(CoreMotion) && (os(iOS) || os(watchOS))
import CoreMotion
#endif

/// Core Motion at 25 Hz -> `DeviceSample` (attitude quaternion, user acceleration in g), on phone or watch.
///
/// Uses the `.xArbitraryZVertical` reference frame on both devices: calibration aligns the two. Built on
/// iOS and watchOS; on Linux it compiles against a stand-in of Core Motion and is tested by delivering
/// stand-in `CMDeviceMotion`s (not built on macOS, which has no device motion).
public final class MotionSource {
    /// The motion manager (one per app, as Apple recommends; pass yours to share it).
    public let manager: CMMotionManager
    private let queue = OperationQueue()

    public init(manager: CMMotionManager = CMMotionManager()) {
        self.manager = manager
        queue.maxConcurrentOperationCount = 1
    }

    /// Start 25 Hz device-motion updates; `handler` runs on a private serial queue.
    public func start(_ handler: @escaping (DeviceSample) -> Void) {
        manager.deviceMotionUpdateInterval = 1.0 / Layout.rateHz
        manager.startDeviceMotionUpdates(using: .xArbitraryZVertical, to: queue) { motion, _ in
            guard let m = motion else { return }
            handler(DeviceSample(motion: m))
        }
    }

    /// Stop the updates.
    public func stop() { manager.stopDeviceMotionUpdates() }
}
#endif
