// Linux stand-in for the part of Nearby Interaction that UWBSource uses. Compiled only where
// the framework is missing, so an app on iOS or watchOS never sees it. Signatures transcribed from
// developer.apple.com/documentation/nearbyinteraction; the internal initialisers exist for tests only.
#if !canImport(Darwin)  // Linux and other non-Apple systems only: never beside the real framework
import Foundation

/// Stand-in of `NISession`: `init()`, `weak var delegate`, `run(_:)`, `pause()`, `invalidate()`, `configuration`.
public final class NISession: NSObject {
    public weak var delegate: NISessionDelegate?
    public private(set) var configuration: NIConfiguration?
    /// Tests: true between `run(_:)` and `pause()` / `invalidate()` (Apple's session does not expose it).
    public private(set) var standInRunning = false
    public override init() { super.init() }
    /// `func run(_ configuration: NIConfiguration)`
    public func run(_ configuration: NIConfiguration) {
        self.configuration = configuration
        standInRunning = true
    }
    /// `func pause()`: stops ranging; `run(_:)` resumes it.
    public func pause() { standInRunning = false }
    /// `func invalidate()`: ends the session.
    public func invalidate() { standInRunning = false }
}
#endif
