#if (canImport(WatchConnectivity) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
import Foundation
#if canImport(WatchConnectivity) && (os(iOS) || os(watchOS))
import WatchConnectivity
#endif

/// Phone side of the watch link: decodes `WatchSampleCodec` batches that arrive through
/// `WCSessionDelegate.session(_:didReceiveMessageData:)` and hands the samples on: as an `AsyncStream`
/// (`samples`, which a `SmartPoserTracker` takes as `SampleSource.watch(_:)`; the session expects watch
/// samples to arrive late and in batches) and to the `onSamples` handler given at init.
///
/// A message that is not a valid batch is counted in `rejectedMessages` and reported to `onError`; the
/// link goes on.
public final class WatchLinkReceiver: NSObject, WCSessionDelegate, @unchecked Sendable {
    // @unchecked Sendable, and why it is safe: `WCSession` is not Sendable. This class sets its delegate and
    // activates it only with `lock` held, and keeps its own mutable state (the counters) under the same lock;
    // the delegate callbacks, on WatchConnectivity's queue, read nothing else but Sendable values (the
    // handlers, the sample stream).

    public let session: WCSession
    private let onSamples: (@Sendable ([WatchSample]) -> Void)?
    private let onError: @Sendable (SmartPoserError) -> Void
    private let lock = NSLock()
    private var received = 0, rejected = 0
    private let stream = SampleStream<WatchSample>()

    /// A link read through `samples`.
    /// - Parameter onError: a message that could not be decoded.
    public init(session: WCSession = .default, onError: @escaping @Sendable (SmartPoserError) -> Void = { _ in }) {
        self.session = session
        self.onSamples = nil
        self.onError = onError
        super.init()
    }

    /// - Parameters:
    ///   - onSamples: each decoded batch, in order of arrival, on WatchConnectivity's delegate queue.
    ///   - onError: a message that could not be decoded.
    public init(session: WCSession = .default, onError: @escaping @Sendable (SmartPoserError) -> Void = { _ in },
                onSamples: @escaping @Sendable ([WatchSample]) -> Void) {
        self.session = session
        self.onSamples = onSamples
        self.onError = onError
        super.init()
    }

    /// Become the session's delegate and activate it.
    public func activate() {
        lock.lock()
        defer { lock.unlock() }
        session.delegate = self
        session.activate()
    }

    /// The watch samples of every batch from now on, in order of arrival, until the stream's consumer goes
    /// away (cancelled, or the stream released), which detaches the link from the session (`activate()` or a
    /// new `samples` attaches it again; the watch keeps sending, the phone no longer takes it), or `stop()`.
    /// The receiver becomes the session's delegate and activates the session if it is not active. At most
    /// `StreamLimits.sampleBuffer` are held for a slow consumer (the newest; the others are counted in
    /// `droppedSamples`).
    public var samples: AsyncStream<WatchSample> {
        attach()
        return stream.open { [self] in detach() }
    }

    /// Detach from the session and finish `samples`.
    public func stop() {
        detach()
        stream.close()
    }

    /// True while the link is the session's delegate (it takes the watch's batches).
    public var isAttached: Bool {
        lock.lock()
        defer { lock.unlock() }
        return session.delegate === self
    }

    /// Valid batches received so far.
    public var receivedBatches: Int { lock.lock(); defer { lock.unlock() }; return received }
    /// Messages refused by the codec.
    public var rejectedMessages: Int { lock.lock(); defer { lock.unlock() }; return rejected }
    /// Samples `samples` dropped because its consumer was slow.
    public var droppedSamples: Int { stream.dropped }

    private func attach() {
        lock.lock()
        defer { lock.unlock() }
        session.delegate = self
        if session.activationState != .activated { session.activate() }
    }

    private func detach() {
        lock.lock()
        defer { lock.unlock() }
        if session.delegate === self { session.delegate = nil }
    }

    public func session(_ session: WCSession, didReceiveMessageData messageData: Data) {
        do {
            let samples = try WatchSampleCodec.decode(messageData)
            lock.lock(); received += 1; lock.unlock()
            onSamples?(samples)
            for s in samples { stream.yield(s) }
        } catch {
            lock.lock(); rejected += 1; lock.unlock()
            onError(error as? SmartPoserError ?? .watchLink("\(error)"))
        }
    }

    public func session(_ session: WCSession, activationDidCompleteWith activationState: WCSessionActivationState, error: Error?) {}

    #if os(iOS) || !canImport(Darwin)
    public func sessionDidBecomeInactive(_ session: WCSession) {}
    public func sessionDidDeactivate(_ session: WCSession) {  // switching watches
        lock.lock()
        defer { lock.unlock() }
        session.activate()
    }
    #endif
}
#endif
