#if (canImport(NearbyInteraction) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
import Foundation
#if canImport(NearbyInteraction) && (os(iOS) || os(watchOS))
import NearbyInteraction
#endif

/// Nearby Interaction (UWB) distance updates -> `UWBSample`s, on the phone with the watch as peer.
///
/// Exchange `NIDiscoveryToken`s over WatchConnectivity, then `run(peer:)`. `distance` is nil when the
/// framework reports none. Built on iOS and watchOS; on Linux it compiles against a stand-in of Nearby Interaction and is tested by
/// calling the delegate method with stand-in `NINearbyObject`s.
public final class UWBSource: NSObject, NISessionDelegate {
    /// The Nearby Interaction session (its `discoveryToken` goes to the watch).
    public let session: NISession
    private let handler: (UWBSample) -> Void
    private let clock: () -> Double

    /// - Parameters:
    ///   - clock: the clock of the motion timestamps (CMDeviceMotion's `timestamp` is seconds since boot,
    ///     which is `ProcessInfo.processInfo.systemUptime`).
    ///   - handler: called with every reading, on the session's delegate queue.
    public init(session: NISession = NISession(), clock: @escaping () -> Double = { ProcessInfo.processInfo.systemUptime },
                handler: @escaping (UWBSample) -> Void) {
        self.session = session
        self.handler = handler
        self.clock = clock
        super.init()
        session.delegate = self
    }

    /// Start ranging with the watch whose discovery token is `token`.
    public func run(peer token: NIDiscoveryToken) {
        session.run(NINearbyPeerConfiguration(peerToken: token))
    }

    public func session(_ session: NISession, didUpdate nearbyObjects: [NINearbyObject]) {
        let t = clock()
        for object in nearbyObjects { handler(UWBSample(object: object, timestamp: t)) }
    }
}
#endif
