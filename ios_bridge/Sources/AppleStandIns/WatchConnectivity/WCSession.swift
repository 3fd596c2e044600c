// Linux stand-in for the part of WatchConnectivity that WatchLinkSender / WatchLinkReceiver
// use. Compiled only where the framework is missing, so an app on iOS or watchOS never sees it. Signatures
// transcribed from developer.apple.com/documentation/watchconnectivity. Tests subclass `WCSession` (via
// @testable import) to connect a sender to a receiver.
#if !canImport(Darwin)  // Linux and other non-Apple systems only: never beside the real framework
import Foundation

/// Stand-in of `WCSession`: `default`, `isSupported()`, `weak var delegate`, `activate()`,
/// `activationState`, `sendMessageData(_:replyHandler:errorHandler:)`. With no counterpart device,
/// `sendMessageData` reports an error.
public class WCSession: NSObject {
    // nonisolated(unsafe): WCSession is not Sendable (nor is Apple's), and `default` hands out one process-wide
    // instance as Apple's does. Safe here: this constant is written once (lazily, by the runtime's once-only
    // global initialisation) and the stand-in session's own state is only touched by the tests that use it.
    nonisolated(unsafe) private static let shared = WCSession()
    /// `class var default: WCSession { get }`
    public class var `default`: WCSession { shared }
    /// `class func isSupported() -> Bool`: false, no watch pairing here.
    public class func isSupported() -> Bool { false }

    public weak var delegate: WCSessionDelegate?
    public internal(set) var activationState: WCSessionActivationState = .notActivated

    override init() { super.init() }

    /// `func activate()`: activates and tells the delegate.
    public func activate() {
        activationState = .activated
        delegate?.session(self, activationDidCompleteWith: .activated, error: nil)
    }

    /// `func sendMessageData(_ data: Data, replyHandler: ((Data) -> Void)?, errorHandler: ((any Error) -> Void)? = nil)`
    public func sendMessageData(_ data: Data, replyHandler: ((Data) -> Void)?, errorHandler: ((Error) -> Void)? = nil) {
        errorHandler?(StandInError.unavailable("WatchConnectivity: no paired device"))
    }
}
#endif
