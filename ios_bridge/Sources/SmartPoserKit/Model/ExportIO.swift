/// The I/O of the exported streaming models, as `smartposer.export.config` (the ArtifactSpecs) writes them:
/// tensor names, shapes (row-major, float32; the stateful model's window states are float16).
///
/// - `SmartPoserStreaming` (stateful, iOS 18+): input `frame` [1, 25]; states `window` and `window_low`
///   [1, 125, 25] (the window rounded to fp16 and what that rounding lost: their sum is the fp32 window);
///   outputs `joints` [1, 9], `distance` [1].
/// - `SmartPoserStreamingStateless` (iOS 16/17): inputs `frame` [1, 25], `window_in` [1, 125, 25];
///   outputs `joints` [1, 9], `distance` [1], `window_out` [1, 125, 25].
public enum ExportIO: Sendable {
    public static let frame = "frame"
    public static let windowIn = "window_in"
    public static let windowOut = "window_out"
    public static let joints = "joints"
    public static let distance = "distance"
    /// The stateful model's state names: the window rounded to fp16, and what that rounding lost.
    public static let stateWindow = "window"
    public static let stateWindowLow = "window_low"

    public static let frameShape = [1, Layout.nFeatures]
    public static let windowShape = [1, Layout.window, Layout.nFeatures]
    public static let jointsShape = [1, Layout.nOutputs]
    public static let distanceShape = [1]

    /// Input names of the stateful (`stateful == true`) or stateless streaming model.
    public static func inputs(stateful: Bool) -> [String: [Int]] {
        stateful ? [frame: frameShape] : [frame: frameShape, windowIn: windowShape]
    }

    /// State names and shapes of the stateful (`stateful == true`) or stateless streaming model.
    public static func states(stateful: Bool) -> [String: [Int]] {
        stateful ? [stateWindow: windowShape, stateWindowLow: windowShape] : [:]
    }

    /// Output names and shapes of the stateful or stateless streaming model.
    public static func outputs(stateful: Bool) -> [String: [Int]] {
        var o = [joints: jointsShape, distance: distanceShape]
        if !stateful { o[windowOut] = windowShape }
        return o
    }

    /// Row-major (C order) strides in elements: what `MLMultiArray(shape:dataType:)` and numpy allocate.
    public static func rowMajorStrides(_ shape: [Int]) -> [Int] {
        var strides = [Int](repeating: 1, count: shape.count)
        var acc = 1
        for k in stride(from: shape.count - 1, through: 0, by: -1) {
            strides[k] = acc
            acc *= shape[k]
        }
        return strides
    }
}
