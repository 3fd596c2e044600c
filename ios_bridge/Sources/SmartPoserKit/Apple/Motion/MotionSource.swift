#if (canImport(CoreMotion) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
import Foundation
#if canImport(CoreMotion) && (os(iOS) || os(watchOS))
import CoreMotion
#endif

/// Core Motion at 25 Hz -> `DeviceSample` (attitude quaternion, user acceleration in g), on phone or watch:
/// as an `AsyncStream` (`samples`, which a `SmartPoserTracker` takes as `SampleSource.phone(_:)`) or through a
/// handler (`start(_:)`).
///
/// Uses the `.xArbitraryZVertical` reference frame on both devices: calibration aligns the two. Built on
/// iOS and watchOS; on Linux it compiles against a stand-in of Core Motion and is tested by delivering
/// stand-in `CMDeviceMotion`s (not built on macOS, which has no device motion).
public final class MotionSource: @unchecked Sendable {
    // @unchecked Sendable, and why it is safe: `CMMotionManager` is not Sendable. This class calls it (start,
    // stop, the update interval) only with `lock` held, and its own mutable state (`handler`) likewise; Core
    // Motion runs the update closure on `queue`, and that closure touches only Sendable values (the sample
    // stream, the handler read under the lock). The manager stays the caller's to share (Core Motion wants
    // one per app), but while this source runs it, other code must not start or stop its device-motion updates.

    /// The motion manager (one per app, as Apple recommends; pass yours to share it).
    public let manager: CMMotionManager
    private let queue = OperationQueue()
    private let lock = NSLock()
    private var handler: (@Sendable (DeviceSample) -> Void)?
    private let stream = SampleStream<DeviceSample>()

    public init(manager: CMMotionManager = CMMotionManager()) {
        self.manager = manager
        queue.maxConcurrentOperationCount = 1
    }

    /// 25 Hz device-motion samples, from now until the stream's consumer goes away (cancelled, or the stream
    /// released), which stops the updates, or `stop()`. At most `StreamLimits.sampleBuffer` are held for a
    /// slow consumer (the newest; the others are counted in `droppedSamples`). A new `samples` or `start(_:)`
    /// finishes the previous stream.
    public var samples: AsyncStream<DeviceSample> {
        startUpdates(nil)
        return stream.open { [self] in stopUpdates() }
    }

    /// Start 25 Hz device-motion updates; `handler` runs on a private serial queue.
    public func start(_ handler: @escaping @Sendable (DeviceSample) -> Void) {
        stream.close()
        startUpdates(handler)
    }

    /// Stop the updates (and finish `samples`).
    public func stop() {
        stopUpdates()
        stream.close()
    }

    /// True while Core Motion delivers updates to this source.
    public var isRunning: Bool {
        lock.lock()
        defer { lock.unlock() }
        return manager.isDeviceMotionActive
    }

    /// Samples `samples` dropped because its consumer was slow.
    public var droppedSamples: Int { stream.dropped }

    private func startUpdates(_ handler: (@Sendable (DeviceSample) -> Void)?) {
        lock.lock()
        defer { lock.unlock() }
        self.handler = handler
        manager.deviceMotionUpdateInterval = 1.0 / Layout.rateHz
        manager.startDeviceMotionUpdates(using: .xArbitraryZVertical, to: queue) { [self] motion, _ in
            guard let m = motion else { return }
            deliver(DeviceSample(motion: m))
        }
    }

    private func stopUpdates() {
        lock.lock()
        defer { lock.unlock() }
        handler = nil
        manager.stopDeviceMotionUpdates()
    }

    private func deliver(_ sample: DeviceSample) {
        lock.lock()
        let handler = handler
        lock.unlock()
        if let handler { handler(sample) } else { stream.yield(sample) }
    }
}
#endif
