import Foundation

/// The model stage: the pose of window index `outputIndex` (frame n-5) of a full window.
///
/// `ReferencePoseModel` (pure Swift, everywhere) and `CoreMLPoseModel` (Apple platforms) conform.
public protocol PoseModel {
    /// window: (125 x 25) row-major feature frames, oldest first. Returns 9 joint values (arm-span units)
    /// and the corrected distance (arm-span units) of frame `outputIndex`.
    func predict(window: ArraySlice<Double>) throws -> (joints: [Double], distance: Double)
    /// Frames per window the model expects (125).
    var window: Int { get }
    /// Window index whose pose `predict` returns (119).
    var outputIndex: Int { get }
    /// Forget any state kept between calls (a streaming model's own rolling window); a new stream follows.
    func reset()
}

extension PoseModel {
    /// Stateless models have nothing to forget.
    public func reset() {}
}
