// Linux stand-in for the part of Nearby Interaction that UWBSource uses. Compiled only where
// the framework is missing, so an app on iOS or watchOS never sees it. Signatures transcribed from
// developer.apple.com/documentation/nearbyinteraction; the internal initialisers exist for tests only.
#if !canImport(Darwin)  // Linux and other non-Apple systems only: never beside the real framework
import Foundation

/// Stand-in of `NINearbyPeerConfiguration`: `init(peerToken:)`, `peerDiscoveryToken`.
public final class NINearbyPeerConfiguration: NIConfiguration {
    public let peerDiscoveryToken: NIDiscoveryToken
    public init(peerToken: NIDiscoveryToken) { peerDiscoveryToken = peerToken }
}
#endif
