/// A `WindowPoseModel` made streaming: it keeps the rolling window (`RollingWindow`: the first frame fills
/// it, the output is of window index `outputIndex`) and runs the window model once per pushed frame.
public final class RollingWindowModel: StreamingPoseModel {
    /// The stateless model run on every window.
    public let base: WindowPoseModel
    private var rolling: RollingWindow

    public init(_ base: WindowPoseModel) {
        self.base = base
        rolling = RollingWindow(window: base.window, lag: base.window - 1 - base.outputIndex)
    }

    public var window: Int { base.window }
    public var outputLag: Int { rolling.lag }

    public func push(frame: [Double]) throws -> ModelOutput? {
        var next = rolling
        guard try next.push(frame, timestamp: 0) != nil else {
            rolling = next
            return nil
        }
        let out = try base.predict(window: next.current)
        rolling = next  // taken only once the model accepted it
        return out
    }

    public func reset() { rolling.reset() }
}

/// The rolling window is mutable state without a lock: it stays in one isolation domain.
@available(*, unavailable, message: "a RollingWindowModel's rolling window belongs to one isolation domain (its session's)")
extension RollingWindowModel: Sendable {}
