/// The feature stage: calibrated orientations, accelerations (m/s^2) and the held distance (m) -> one
/// 25-feature frame of docs/frame_layout.md. `FeatureEncoder` is the implementation.
public protocol FeatureEncoding {
    /// The wearer's arm span in metres (distance and joints are in arm-span units).
    var armSpan: Double { get }
    /// One frame's 25 features; `index` names the frame in errors.
    func encode(phoneRot: Mat3, watchRot: Mat3, phoneAcc: Vec3, watchAcc: Vec3, distance: Double, index: Int?) throws -> [Double]
}
