/// The package's one availability check (`#available(iOS 18.0, macOS 15.0, watchOS 11.0, tvOS 18.0, *)`):
/// every use of an API newer than the deployment targets goes through it. Linux (the stand-ins) passes.
enum Availability {
    /// Stateful Core ML (`MLState`): the stateful `SmartPoserStreaming` export runs; nil before iOS 18 /
    /// macOS 15 / watchOS 11 / tvOS 18, where only `SmartPoserStreamingStateless` does.
    static var statefulCoreML: StatefulCoreMLSupport? {
        if #available(iOS 18.0, macOS 15.0, watchOS 11.0, tvOS 18.0, *) { return StatefulCoreML() }
        return nil
    }
}
