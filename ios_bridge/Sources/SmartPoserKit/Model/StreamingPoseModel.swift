/// A streaming model that owns its state: push the feature frames of one stream in order, one call each,
/// and get the output of the frame `outputLag` before the newest.
///
/// `CoreMLPoseModel` (the exported streaming models keep the window inside Core ML) and `RollingWindowModel`
/// (any `WindowPoseModel`, e.g. `ReferencePoseModel().streaming()`) conform. `SmartPoserSession` drives one.
public protocol StreamingPoseModel: AnyObject {
    /// Frames of history the model keeps (125).
    var window: Int { get }
    /// Frames between the newest pushed frame and the frame whose output `push` returns (5).
    var outputLag: Int { get }
    /// Push frame n (25 features). Returns the output of frame n - `outputLag`, or nil for the first
    /// `outputLag` pushes (that frame does not exist yet). A frame that throws is not taken.
    func push(frame: [Double]) throws -> ModelOutput?
    /// Forget the stream: the next push is frame 0 of a new one.
    func reset()
}
