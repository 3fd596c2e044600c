#if (canImport(WatchConnectivity) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
import Foundation
#if canImport(WatchConnectivity) && (os(iOS) || os(watchOS))
import WatchConnectivity
#endif

/// Watch side of the watch link: batches watch samples (`batchSize`, 5 by default = 200 ms at 25 Hz) and
/// sends each batch with `WCSession.sendMessageData` in the `WatchSampleCodec` format. The phone's
/// `WatchLinkReceiver` decodes them; the frame assembler expects them 50-100 ms late.
///
/// Thread-safe: `send` may be called from the Core Motion queue while WatchConnectivity reports errors
/// on its own queue. A batch that fails to send is counted in `failedBatches` and dropped (the assembler
/// marks the frames it leaves without watch data as stale).
public final class WatchLinkSender: NSObject, WCSessionDelegate, @unchecked Sendable {
    // @unchecked Sendable, and why it is safe: `WCSession` is not Sendable, and `send` runs on whatever thread
    // calls it (Core Motion's queue) while failures are reported on WatchConnectivity's. The batch and the
    // counters are touched only under `lock`; the session is touched under `sessionLock` (a second lock: a
    // session may report a failure from inside `sendMessageData`, and that report takes `lock`).
    public let session: WCSession
    public let batchSize: Int
    private let lock = NSLock()
    private let sessionLock = NSLock()
    private var pending: [WatchSample] = []
    private var sent = 0, failed = 0

    public init(session: WCSession = .default, batchSize: Int = 5) {
        self.session = session
        self.batchSize = max(1, min(batchSize, WatchSampleCodec.maxSamples))
        super.init()
    }

    /// Become the session's delegate and activate it (call once, before sending).
    public func activate() {
        sessionLock.lock()
        defer { sessionLock.unlock() }
        session.delegate = self
        session.activate()
    }

    /// Batches sent so far.
    public var sentBatches: Int { lock.lock(); defer { lock.unlock() }; return sent }
    /// Batches WatchConnectivity reported as failed.
    public var failedBatches: Int { lock.lock(); defer { lock.unlock() }; return failed }

    /// Queue one sample; a full batch is sent at once.
    public func send(_ sample: WatchSample) {
        lock.lock()
        pending.append(sample)
        let batch = pending.count >= batchSize ? take() : nil
        lock.unlock()
        if let batch { transmit(batch) }
    }

    /// Send what is queued now (e.g. when the workout ends).
    public func flush() {
        lock.lock()
        let batch = pending.isEmpty ? nil : take()
        lock.unlock()
        if let batch { transmit(batch) }
    }

    private func take() -> [WatchSample] {
        let b = pending
        pending.removeAll(keepingCapacity: true)
        return b
    }

    private func transmit(_ batch: [WatchSample]) {
        guard let data = try? WatchSampleCodec.encode(batch) else { return }
        lock.lock(); sent += 1; lock.unlock()
        sessionLock.lock()
        defer { sessionLock.unlock() }
        session.sendMessageData(data, replyHandler: nil) { [weak self] _ in
            guard let self else { return }
            self.lock.lock(); self.failed += 1; self.lock.unlock()
        }
    }

    public func session(_ session: WCSession, activationDidCompleteWith activationState: WCSessionActivationState, error: Error?) {}

    #if os(iOS) || !canImport(Darwin)
    public func sessionDidBecomeInactive(_ session: WCSession) {}
    public func sessionDidDeactivate(_ session: WCSession) { session.activate() }
    #endif
}
#endif
