#if (canImport(WatchConnectivity) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
import Foundation
#if canImport(WatchConnectivity) && (os(iOS) || os(watchOS))
import WatchConnectivity
#endif

/// Phone side of the watch link: decodes `WatchSampleCodec` batches that arrive through
/// `WCSessionDelegate.session(_:didReceiveMessageData:)` and hands the samples on, for example to
/// `SmartPoserSession.push(watch:phase:)` (which expects watch samples to arrive late and in batches).
///
/// A message that is not a valid batch is counted in `rejectedMessages` and reported to `onError`; the
/// link goes on.
public final class WatchLinkReceiver: NSObject, WCSessionDelegate {
    public let session: WCSession
    private let onSamples: ([WatchSample]) -> Void
    private let onError: (SmartPoserError) -> Void
    private let lock = NSLock()
    private var received = 0, rejected = 0

    /// - Parameters:
    ///   - onSamples: each decoded batch, in order of arrival, on WatchConnectivity's delegate queue.
    ///   - onError: a message that could not be decoded.
    public init(session: WCSession = .default, onError: @escaping (SmartPoserError) -> Void = { _ in },
                onSamples: @escaping ([WatchSample]) -> Void) {
        self.session = session
        self.onSamples = onSamples
        self.onError = onError
        super.init()
    }

    /// Push every received watch sample into `sink` (a `SmartPoserSession`) on `queue`, which must be the
    /// serial queue the app pushes phone and UWB samples on, tagged with `phase()` (read on `queue`: the
    /// app's current calibration phase; the watch link carries none). `onPoses` gets the poses those samples
    /// completed; samples the session drops are counted in its `stats`.
    public convenience init(session: WCSession = .default, feeding sink: SampleSink, on queue: DispatchQueue,
                            phase: @escaping () -> LivePhase = { .live },
                            onPoses: @escaping ([Pose]) -> Void, onError: @escaping (SmartPoserError) -> Void = { _ in }) {
        self.init(session: session, onError: onError) { samples in
            queue.async {
                let p = phase()
                let poses = samples.flatMap { sink.push(watch: $0, phase: p) }
                if !poses.isEmpty { onPoses(poses) }
            }
        }
    }

    /// Become the session's delegate and activate it.
    public func activate() {
        session.delegate = self
        session.activate()
    }

    /// Valid batches received so far.
    public var receivedBatches: Int { lock.lock(); defer { lock.unlock() }; return received }
    /// Messages refused by the codec.
    public var rejectedMessages: Int { lock.lock(); defer { lock.unlock() }; return rejected }

    public func session(_ session: WCSession, didReceiveMessageData messageData: Data) {
        do {
            let samples = try WatchSampleCodec.decode(messageData)
            lock.lock(); received += 1; lock.unlock()
            onSamples(samples)
        } catch {
            lock.lock(); rejected += 1; lock.unlock()
            onError(error as? SmartPoserError ?? .watchLink("\(error)"))
        }
    }

    public func session(_ session: WCSession, activationDidCompleteWith activationState: WCSessionActivationState, error: Error?) {}

    #if os(iOS) || !canImport(Darwin)
    public func sessionDidBecomeInactive(_ session: WCSession) {}
    public func sessionDidDeactivate(_ session: WCSession) { session.activate() }  // switching watches
    #endif
}
#endif
