// The frame layout of runtime_ref/layout.py and docs/frame_layout.md (layout v1). LayoutFixtureTests compares
// every constant here with the `layout.json` that `smartposer fixtures` writes from
// runtime_ref (`layout_metadata()` and the constants behind it), so a change on either side fails the tests.
// A model whose metadata disagrees with these numbers is refused (see ModelMetadata).

/// The numbers of the frame layout (layout version 1): window, rate, lag, feature offsets, tolerances.
public enum Layout: Sendable {
    /// Layout version a model must carry in `com.smartposer.layout_version`.
    public static let version = 1
    /// Frames per model window (5 s).
    public static let window = 125
    /// The system's frame rate (the IMU rate).
    public static let rateHz = 25.0
    /// The reported pose is of the frame this many before the newest (200 ms).
    public static let outputLag = 5
    /// Window index of the reported frame (119).
    public static let outputIndex = window - 1 - outputLag
    /// Accelerations in m/s^2 are multiplied by this.
    public static let accScale = 1.0 / 30.0
    /// Plausible arm spans in metres; anything else is refused.
    public static let armSpanRange: ClosedRange<Double> = 1.0...2.5
    /// Max abs entry of R^T R - I and |det R - 1| for a rotation.
    public static let rotationTolerance = 1e-3
    /// Max | |q| - 1 | before a quaternion is refused (else renormalised): the one rule of every check, the
    /// session's included (runtime_ref `layout.QUATERNION_NORM_TOLERANCE`).
    public static let quaternionNormTolerance = 1e-2
    /// Largest plausible |feature|; a frame beyond it is refused (runtime_ref `layout.MAX_FEATURE_ABS`).
    public static let maxFeatureAbs = 100.0
    /// m/s^2 per g: Core Motion user acceleration is in g.
    public static let gravity = 9.80665
    /// Features per frame.
    public static let nFeatures = 25
    /// Joints per pose (shoulder, elbow, wrist).
    public static let nJoints = 3
    /// Model outputs per frame (3 joints x XYZ).
    public static let nOutputs = 9
    /// Upper arm and forearm as fractions of the arm span (Drillis & Contini 1966; runtime_ref/layout.py):
    /// the model projects its joints onto these lengths; a wearer's measured lengths rescale them exactly.
    public static let upperArmPerSpan = 0.186
    public static let forearmPerSpan = 0.146
    /// Keeps the bone projection finite for a zero-length segment (sqrt(|v|^2 + eps^2)).
    public static let boneEps = 1e-3
    /// A wearer's measured upper arm or forearm in metres must lie here (runtime_ref `bones.BONE_RANGE_M`).
    public static let boneLengthRange: ClosedRange<Double> = 0.1...0.6
    /// Joint order of the output.
    public static let joints = ["shoulder", "elbow", "wrist"]

    /// The 25 feature names, in frame order (`com.smartposer.feature_names`).
    public static let featureNames: [String] = ["distance"]
        + ["phone_rot", "watch_rel_rot"].flatMap { b in (0..<3).flatMap { r in (0..<3).map { c in "\(b)_\(r)\(c)" } } }
        + ["phone_acc", "watch_rel_acc"].flatMap { b in ["x", "y", "z"].map { "\(b)_\($0)" } }

    /// Feature offsets (docs/frame_layout.md).
    public static let distance = 0..<1
    public static let phoneRot = 1..<10
    public static let watchRelRot = 10..<19
    public static let phoneAcc = 19..<22
    public static let watchRelAcc = 22..<25

    /// Reverse-DNS metadata keys that every exported artifact carries.
    public static let metadataPrefix = "com.smartposer."
    public static let metadataKeyLayoutVersion = metadataPrefix + "layout_version"
    public static let metadataKeyWindow = metadataPrefix + "window"
    public static let metadataKeyRate = metadataPrefix + "rate_hz"
    public static let metadataKeyOutputLag = metadataPrefix + "output_lag"
    public static let metadataKeyOutputIndex = metadataPrefix + "output_index"
    public static let metadataKeyToolkitVersion = metadataPrefix + "toolkit_version"
}
