#if (canImport(NearbyInteraction) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
import Foundation
#if canImport(NearbyInteraction) && (os(iOS) || os(watchOS))
import NearbyInteraction
#endif

/// Nearby Interaction (UWB) distance updates -> `UWBSample`s, on the phone with the watch as peer: as an
/// `AsyncStream` (`samples`, which a `SmartPoserTracker` takes as `SampleSource.uwb(_:)`) or through the
/// handler given at init.
///
/// Exchange `NIDiscoveryToken`s over WatchConnectivity, then `run(peer:)`. `distance` is nil when the
/// framework reports none. Built on iOS and watchOS; on Linux it compiles against a stand-in of Nearby
/// Interaction and is tested by calling the delegate method with stand-in `NINearbyObject`s.
public final class UWBSource: NSObject, NISessionDelegate, @unchecked Sendable {
    // @unchecked Sendable, and why it is safe: `NISession` is not Sendable. After init (which sets the
    // delegate) this class calls it (`run`, `pause`) only with `lock` held; the delegate callback, on the
    // session's delegate queue, reads nothing but Sendable values (`clock`, `handler`, the sample stream).
    // The session is public for its `discoveryToken` (sent to the watch); other code must not run or pause it
    // while this source streams.

    /// The Nearby Interaction session (its `discoveryToken` goes to the watch).
    public let session: NISession
    private let handler: (@Sendable (UWBSample) -> Void)?
    private let clock: @Sendable () -> Double
    private let lock = NSLock()
    private let stream = SampleStream<UWBSample>()

    /// - Parameters:
    ///   - clock: the clock of the motion timestamps (CMDeviceMotion's `timestamp` is seconds since boot,
    ///     which is `ProcessInfo.processInfo.systemUptime`).
    ///   - handler: called with every reading, on the session's delegate queue (nil: read `samples`).
    public init(session: NISession = NISession(), clock: @escaping @Sendable () -> Double = { ProcessInfo.processInfo.systemUptime },
                handler: (@Sendable (UWBSample) -> Void)? = nil) {
        self.session = session
        self.handler = handler
        self.clock = clock
        super.init()
        session.delegate = self
    }

    /// Start (or resume) ranging with the watch whose discovery token is `token`.
    public func run(peer token: NIDiscoveryToken) {
        lock.lock()
        defer { lock.unlock() }
        session.run(NINearbyPeerConfiguration(peerToken: token))
    }

    /// The readings from now on, until the stream's consumer goes away (cancelled, or the stream released),
    /// which pauses the session (`run(peer:)` resumes it), or `stop()`. At most `StreamLimits.sampleBuffer`
    /// are held for a slow consumer (the newest; the others are counted in `droppedSamples`).
    public var samples: AsyncStream<UWBSample> { stream.open { [self] in pause() } }

    /// Pause ranging and finish `samples`.
    public func stop() {
        pause()
        stream.close()
    }

    /// Readings `samples` dropped because its consumer was slow.
    public var droppedSamples: Int { stream.dropped }

    private func pause() {
        lock.lock()
        defer { lock.unlock() }
        session.pause()
    }

    public func session(_ session: NISession, didUpdate nearbyObjects: [NINearbyObject]) {
        let t = clock()
        for object in nearbyObjects {
            let sample = UWBSample(object: object, timestamp: t)
            handler?(sample)
            stream.yield(sample)
        }
    }
}
#endif
