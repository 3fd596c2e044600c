// Linux stand-in for the part of WatchConnectivity that WatchLinkSender / WatchLinkReceiver
// use. Compiled only where the framework is missing, so an app on iOS or watchOS never sees it. Signatures
// transcribed from developer.apple.com/documentation/watchconnectivity. Tests subclass `WCSession` (via
// @testable import) to connect a sender to a receiver.
#if !canImport(Darwin)  // Linux and other non-Apple systems only: never beside the real framework
import Foundation

/// Stand-in of `WCSessionActivationState`.
public enum WCSessionActivationState: Int, Sendable {
    case notActivated = 0, inactive = 1, activated = 2
}
#endif
