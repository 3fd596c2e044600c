@testable import SmartPoserKit

/// A streaming model that returns a fixed arm and the distance feature of frame n-5: fast, and its outputs
/// say which frame they are of. `resets` counts `reset()` calls.
final class FixedArmModel: StreamingPoseModel {
    let window = Layout.window, outputLag = Layout.outputLag
    var resets = 0
    private var distances: [Double] = []

    func push(frame: [Double]) throws -> ModelOutput? {
        distances.append(frame[0])
        guard distances.count > outputLag else { return nil }
        return ([0, 0, 0, 0, -0.15, -0.1, 0, -0.3, -0.2], distances[distances.count - 1 - outputLag])
    }

    func reset() {
        resets += 1
        distances = []
    }
}
