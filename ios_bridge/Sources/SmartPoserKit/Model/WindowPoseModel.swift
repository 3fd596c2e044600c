/// A stateless model: a whole window of feature frames in, the output of one window index out.
///
/// Every call is independent (the caller keeps the window, e.g. a `RollingWindow`). `ReferencePoseModel`
/// conforms; `streaming()` turns any window model into a `StreamingPoseModel` (it then owns the window).
public protocol WindowPoseModel {
    /// Frames per window the model expects (125).
    var window: Int { get }
    /// The window index whose output `predict` returns (119: frame n-5 of a window ending at frame n).
    var outputIndex: Int { get }
    /// window: (`window` x 25) row-major feature frames, oldest first. Returns the output of frame `outputIndex`.
    func predict(window: ArraySlice<Double>) throws -> ModelOutput
}

extension WindowPoseModel {
    /// This model as a `StreamingPoseModel`: a `RollingWindowModel` that keeps the window (with the warm-up
    /// of docs/frame_layout.md) and runs `predict` on it once per pushed frame.
    public func streaming() -> RollingWindowModel { RollingWindowModel(self) }
}
