// Linux stand-in for the part of WatchConnectivity that WatchLinkSender / WatchLinkReceiver
// use. Compiled only where the framework is missing, so an app on iOS or watchOS never sees it. Signatures
// transcribed from developer.apple.com/documentation/watchconnectivity. Tests subclass `WCSession` (via
// @testable import) to connect a sender to a receiver.
#if !canImport(Darwin)  // Linux and other non-Apple systems only: never beside the real framework
import Foundation

/// Stand-in of `WCSessionDelegate`: the required activation callback, the (optional in Apple's protocol)
/// `session(_:didReceiveMessageData:)`, and iOS's `sessionDidBecomeInactive(_:)` / `sessionDidDeactivate(_:)`.
public protocol WCSessionDelegate: AnyObject {
    func session(_ session: WCSession, activationDidCompleteWith activationState: WCSessionActivationState, error: Error?)
    func session(_ session: WCSession, didReceiveMessageData messageData: Data)
    func sessionDidBecomeInactive(_ session: WCSession)
    func sessionDidDeactivate(_ session: WCSession)
}

extension WCSessionDelegate {
    public func session(_ session: WCSession, didReceiveMessageData messageData: Data) {}
    public func sessionDidBecomeInactive(_ session: WCSession) {}
    public func sessionDidDeactivate(_ session: WCSession) {}
}
#endif
