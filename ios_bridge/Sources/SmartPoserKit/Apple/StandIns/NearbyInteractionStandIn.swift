// Linux (and macOS) stand-in for the part of Nearby Interaction that UWBSource uses. Compiled only where
// the framework is missing, so an app on iOS or watchOS never sees it. Signatures transcribed from
// developer.apple.com/documentation/nearbyinteraction; the internal initialisers exist for tests only.
#if !(canImport(NearbyInteraction) && (os(iOS) || os(watchOS)))
import Foundation

/// Stand-in of `NIDiscoveryToken`.
public final class NIDiscoveryToken: NSObject {
    let name: String
    init(name: String) { self.name = name }
}

/// Stand-in of `NIConfiguration`.
public class NIConfiguration: NSObject {}

/// Stand-in of `NINearbyPeerConfiguration`: `init(peerToken:)`, `peerDiscoveryToken`.
public final class NINearbyPeerConfiguration: NIConfiguration {
    public let peerDiscoveryToken: NIDiscoveryToken
    public init(peerToken: NIDiscoveryToken) { peerDiscoveryToken = peerToken }
}

/// Stand-in of `NINearbyObject`: `var distance: Float? { get }` (metres, nil when unavailable).
public final class NINearbyObject: NSObject {
    public let distance: Float?
    init(distance: Float?) { self.distance = distance }
}

/// Stand-in of `NISessionDelegate`: `session(_:didUpdate:)` (optional in Apple's protocol).
public protocol NISessionDelegate: AnyObject {
    func session(_ session: NISession, didUpdate nearbyObjects: [NINearbyObject])
}

extension NISessionDelegate {
    public func session(_ session: NISession, didUpdate nearbyObjects: [NINearbyObject]) {}
}

/// Stand-in of `NISession`: `init()`, `weak var delegate`, `run(_:)`, `configuration`.
public final class NISession: NSObject {
    public weak var delegate: NISessionDelegate?
    public private(set) var configuration: NIConfiguration?
    public override init() { super.init() }
    public func run(_ configuration: NIConfiguration) { self.configuration = configuration }
}
#endif
