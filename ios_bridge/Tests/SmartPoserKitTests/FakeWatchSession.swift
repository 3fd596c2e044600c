#if !canImport(Darwin)
import Foundation

@testable import SmartPoserKit
#if os(Linux)
@testable import AppleStandIns
#endif

/// A WatchConnectivity session stand-in connected to a peer: `sendMessageData` delivers the data to the
/// peer's delegate (`session(_:didReceiveMessageData:)`), as a paired phone would, or fails on demand.
final class FakeWatchSession: WCSession {
    weak var peer: FakeWatchSession?
    var failing = false
    private(set) var sent: [Data] = []

    override func sendMessageData(_ data: Data, replyHandler: ((Data) -> Void)?, errorHandler: ((Error) -> Void)? = nil) {
        sent.append(data)
        guard !failing, let peer, peer.activationState == .activated else {
            errorHandler?(StandInError.unavailable("fake: counterpart not reachable"))
            return
        }
        peer.delegate?.session(peer, didReceiveMessageData: data)
    }
}
#endif
