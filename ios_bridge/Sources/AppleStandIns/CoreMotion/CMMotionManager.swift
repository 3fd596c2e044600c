// Linux stand-in for the part of Core Motion that MotionSource uses. Compiled only where the
// phone/watch Core Motion is missing, so an app on iOS or watchOS never sees it. Signatures transcribed from
// developer.apple.com/documentation/coremotion; `standInDeliver` and the memberwise initialisers exist
// for tests only.
#if !canImport(Darwin)  // Linux and other non-Apple systems only: never beside the real framework
import Foundation

/// Stand-in of `CMMotionManager`: `deviceMotionUpdateInterval`,
/// `startDeviceMotionUpdates(using:to:withHandler:)`, `stopDeviceMotionUpdates()`, `isDeviceMotionActive`.
public final class CMMotionManager {
    public var deviceMotionUpdateInterval: TimeInterval = 0.01
    private(set) var handler: CMDeviceMotionHandler?
    private(set) var referenceFrame: CMAttitudeReferenceFrame?

    /// `var isDeviceMotionActive: Bool { get }`
    public var isDeviceMotionActive: Bool { handler != nil }

    public init() {}

    public func startDeviceMotionUpdates(using referenceFrame: CMAttitudeReferenceFrame, to queue: OperationQueue,
                                         withHandler handler: @escaping CMDeviceMotionHandler) {
        self.referenceFrame = referenceFrame
        self.handler = handler
    }

    public func stopDeviceMotionUpdates() { handler = nil }

    /// Tests: deliver one update to the running handler, synchronously.
    func standInDeliver(_ motion: CMDeviceMotion?) { handler?(motion, nil) }
}
#endif
