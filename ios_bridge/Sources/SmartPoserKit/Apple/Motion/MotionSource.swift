// Thin adapters from Apple's frameworks to SmartPoserKit's platform-free samples. They exist only where the
// frameworks do; everything they feed is tested on Linux through the same sample types.

#if canImport(CoreMotion)
import CoreMotion
import Foundation

/// Core Motion at 25 Hz -> DeviceSample (attitude quaternion, user acceleration in g).
/// Use the same reference frame on phone and watch (`.xArbitraryZVertical`): calibration aligns the two.
public final class MotionSource {
    private let manager = CMMotionManager()
    private let queue = OperationQueue()

    public init() { queue.maxConcurrentOperationCount = 1 }

    public func start(_ handler: @escaping (DeviceSample) -> Void) {
        manager.deviceMotionUpdateInterval = 1.0 / Layout.rateHz
        manager.startDeviceMotionUpdates(using: .xArbitraryZVertical, to: queue) { motion, _ in
            guard let m = motion else { return }
            let q = m.attitude.quaternion
            let a = m.userAcceleration
            handler(DeviceSample(timestamp: m.timestamp, attitude: Quaternion(x: q.x, y: q.y, z: q.z, w: q.w),
                                 userAccelerationG: Vec3(a.x, a.y, a.z)))
        }
    }

    public func stop() { manager.stopDeviceMotionUpdates() }
}
#endif

#if canImport(NearbyInteraction)
import Foundation
import NearbyInteraction

/// Nearby Interaction (UWB) distance updates -> UWBSample. `distance` is nil when the framework reports none.
/// The session runs on the phone with the watch as peer; exchange discovery tokens over WatchConnectivity.
public final class UWBSource: NSObject, NISessionDelegate {
    public let session = NISession()
    private let handler: (UWBSample) -> Void
    private let clock: () -> Double

    /// `clock` must be the clock of the motion timestamps (e.g. ProcessInfo.processInfo.systemUptime).
    public init(clock: @escaping () -> Double = { ProcessInfo.processInfo.systemUptime }, handler: @escaping (UWBSample) -> Void) {
        self.handler = handler
        self.clock = clock
        super.init()
        session.delegate = self
    }

    public func run(peer token: NIDiscoveryToken) {
        session.run(NINearbyPeerConfiguration(peerToken: token))
    }

    public func session(_ session: NISession, didUpdate nearbyObjects: [NINearbyObject]) {
        for object in nearbyObjects {
            handler(UWBSample(timestamp: clock(), distance: object.distance.map(Double.init)))
        }
    }
}
#endif
