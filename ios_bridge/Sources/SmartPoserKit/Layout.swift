// The frame layout, copied one to one from runtime_ref/layout.py and docs/frame_layout.md (layout v1).
// A model whose metadata disagrees with these numbers is refused (see PoseModel / ModelMetadata).

public enum Layout {
    public static let version = 1
    public static let window = 125
    public static let rateHz = 25.0
    public static let outputLag = 5
    public static let outputIndex = window - 1 - outputLag  // 119
    public static let accScale = 1.0 / 30.0
    public static let armSpanRange: ClosedRange<Double> = 1.0...2.5
    public static let rotationTolerance = 1e-3
    public static let quaternionNormTolerance = 1e-2
    public static let gravity = 9.80665  // m/s^2 per g: Core Motion user acceleration is in g
    public static let nFeatures = 25
    public static let nJoints = 3
    public static let nOutputs = 9
    public static let joints = ["shoulder", "elbow", "wrist"]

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
}
